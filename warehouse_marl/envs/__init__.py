"""The environments: the PettingZoo AEC env (``aec``) and the paper's dispatching-agent Gymnasium env (``dispatch``).

Importing ``warehouse_marl`` registers both (if gymnasium and pettingzoo are installed).
"""
