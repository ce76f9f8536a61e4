"""Deprecated alias of :mod:`warehouse_marl.core.scenarios` (the registry moved to the core); kept for one release."""

from warehouse_marl.core.scenarios import *  # noqa: F401,F403
from warehouse_marl.core.scenarios import __all__, maps_dir  # noqa: F401
