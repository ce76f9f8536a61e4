"""Deprecated alias: the dispatching-agent episode states moved to :mod:`warehouse_marl.core.dispatch_state`, the
experts and planner to :mod:`warehouse_marl.core.experts`; kept for one release."""

from warehouse_marl.core.dispatch_state import *  # noqa: F401,F403
from warehouse_marl.core.experts import *  # noqa: F401,F403
