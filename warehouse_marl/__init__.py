"""warehouse_marl: a benchmark for dispatching autonomous mobile robots in a warehouse.

It reproduces Li et al., "Task selection by autonomous mobile robots in a
warehouse using deep reinforcement learning" (WSC 2019). The simulator core
(``warehouse_marl.core``) needs numpy alone; this module loads the layers above
it only when one of their names is used.

``import warehouse_marl`` registers every Gymnasium and PettingZoo id, as the
ecosystem expects (Gymnasium 1.x has no plugin entry points: the import is the
hook), without importing either library itself: the ids are registered at once
where Gymnasium or PettingZoo is already imported, else right after the first of
them is (so ``import warehouse_marl.core`` stays numpy-only).

Quick use::

    from warehouse_marl import get_scenario, make_policy
    print(get_scenario("S2A4").run(make_policy("std"), seed=1).summary())

    import gymnasium, warehouse_marl                            # registers the Gymnasium and PettingZoo ids
    aec = warehouse_marl.env(scenario="S2A4")                   # PettingZoo AEC env, an agent per AMR
    par = warehouse_marl.parallel_env(scenario="S2A4")          # PettingZoo Parallel env: idle AMRs act at once
    dispatch = gymnasium.make("warehouse_marl/Dispatch-S2A3-v0")  # the paper's dispatching-agent view
"""

from __future__ import annotations

import importlib
import importlib.abc
import sys

from warehouse_marl._version import __version__

_LAZY = {
    "make_policy": "warehouse_marl.policies",
    "policy_names": "warehouse_marl.policies",
    "register_policy": "warehouse_marl.policies",
    "custom_scenario": "warehouse_marl.core.scenarios",
    "get_scenario": "warehouse_marl.core.scenarios",
    "register_scenario": "warehouse_marl.core.scenarios",
    "scenario_ids": "warehouse_marl.core.scenarios",
    "env": "warehouse_marl.envs",
    "parallel_env": "warehouse_marl.envs",
    "raw_env": "warehouse_marl.envs",
}


def __getattr__(name: str):
    """The public names, each imported from its layer on first use (so ``import warehouse_marl.core`` stays light)."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'warehouse_marl' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_LAZY])


_REGISTRIES = ("gymnasium", "pettingzoo")  # the libraries whose import registers the ids


def _register_envs() -> None:
    """Register every Gymnasium and PettingZoo id (:func:`warehouse_marl.envs.registration.register_envs`)."""
    from warehouse_marl.envs.registration import register_envs

    register_envs()


class _RegisterAfterImport(importlib.abc.MetaPathFinder):
    """Registers the ids once Gymnasium or PettingZoo has been imported, then leaves ``sys.meta_path``.

    It finds nothing itself: for either library it asks the other finders for the spec and wraps its loader's
    ``exec_module``, so the library loads as usual and the ids are registered right after. An import of one
    inside the other (PettingZoo imports Gymnasium) registers once the outer import has finished.
    """

    def __init__(self) -> None:
        self.loading = 0  # hooked imports in progress

    def find_spec(self, name, path, target=None):
        if name not in _REGISTRIES:
            return None
        for finder in sys.meta_path:
            if finder is self or not hasattr(finder, "find_spec"):
                continue
            spec = finder.find_spec(name, path, target)
            if spec is not None:
                break
        else:
            return None
        loader = spec.loader
        if loader is None or not hasattr(loader, "exec_module"):
            return spec
        execute = loader.exec_module

        def exec_module(module):
            self.loading += 1
            try:
                execute(module)
            finally:
                self.loading -= 1
                del loader.exec_module  # back to the loader's own method
            if self.loading == 0 and self in sys.meta_path:
                sys.meta_path.remove(self)
                _register_envs()

        try:
            loader.exec_module = exec_module
        except AttributeError:  # a loader that takes no attributes: the package's own import registers then
            pass
        return spec


def _register_when_imported() -> None:
    """Register the ids now if Gymnasium or PettingZoo is loaded, else as soon as one of them is."""
    if any(name in sys.modules for name in _REGISTRIES):
        _register_envs()
    elif not any(isinstance(finder, _RegisterAfterImport) for finder in sys.meta_path):
        sys.meta_path.insert(0, _RegisterAfterImport())


_register_when_imported()

__all__ = [
    "__version__", "custom_scenario", "env", "parallel_env", "raw_env", "get_scenario", "make_policy", "policy_names",
    "register_policy", "register_scenario", "scenario_ids",
]
