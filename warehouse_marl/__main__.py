"""``python -m warehouse_marl``: the ``warehouse-marl`` command line (see :mod:`warehouse_marl.cli`)."""

from warehouse_marl.cli import main

if __name__ == "__main__":
    raise SystemExit(main())
