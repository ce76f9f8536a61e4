"""Deprecated alias of :mod:`warehouse_marl.core.seeds` (the seed sets moved to the core); kept for one release."""

from warehouse_marl.core.seeds import *  # noqa: F401,F403
from warehouse_marl.core.seeds import __all__  # noqa: F401
