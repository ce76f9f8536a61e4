"""``python -m warehouse_marl.cli``: the same command line as ``warehouse-marl`` and ``python -m warehouse_marl``."""

from warehouse_marl.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
