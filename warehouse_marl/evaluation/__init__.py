"""Evaluation: published seed sets, the replication runner and summary statistics.

``evaluate(["S2A4"], ["std", "random"], 100)`` runs both policies on the first
100 official seeds of S2A4 and returns plain data; ``paired_difference`` gives
the paper's "Diff." with its std and a 95% t confidence interval.
"""

from warehouse_marl.core.seeds import (
    DEV_SEEDS,
    OFFICIAL_SEEDS,
    SEED_SETS,
    SEEDS_PER_SET,
    TRAINING_SEED_BASE,
    all_seeds,
    is_training_seed,
    scenario_name,
    seeds_for,
    training_seeds,
)
from warehouse_marl.evaluation.runner import MEASURES, evaluate, run_replication
from warehouse_marl.evaluation.stats import (
    PairedDifference,
    mean,
    paired_difference,
    sample_std,
    summarize,
    t_cdf,
    t_quantile,
    t_sf,
)

__all__ = [
    "DEV_SEEDS", "MEASURES", "OFFICIAL_SEEDS", "SEED_SETS", "SEEDS_PER_SET", "TRAINING_SEED_BASE",
    "PairedDifference", "all_seeds", "evaluate", "is_training_seed", "mean", "paired_difference",
    "run_replication", "sample_std", "scenario_name", "seeds_for", "summarize", "t_cdf", "t_quantile", "t_sf",
    "training_seeds",
]
