"""Smoke tests of the training-library examples in ``examples/``: each loop runs and honours the action masks.

One test per example and path (a few hundred steps, ``slow``), each skipped with the install line when its
library is not installed. CI's venv (``.[test,ecosystem]``) has Tianshou, TorchRL and SuperSuit; RLlib pins
gymnasium 1.2.2 and AgileRL pettingzoo < 1.27, so theirs run in venvs of their own (``docs/ecosystem.md`` has
the install lines and what each library needed). Run one library's in its venv, e.g.::

    /path/to/rllib-venv/bin/python -m pytest tests/test_examples.py -k rllib

The examples assert that no action fell outside the mask it was chosen on; in the AEC env, that no action was
invalid; in the Parallel env, that every invalid action was a clash (two AMRs asking together picked one task;
the env serves them in AMR order). The counter tests check that the counters behind those assertions do count
an invalid action and tell a clash from an action outside the mask, so a zero means something.
"""

from __future__ import annotations

import importlib
import sys
from types import ModuleType

import numpy as np
import pytest

from tests.helpers import REPO_ROOT

EXAMPLES = REPO_ROOT / "examples"
PZ_WRAPPERS = "PettingZoo's own Box wrappers (FrameStackV3, ...) need pettingzoo 1.28"


def need(module: str, install: str) -> ModuleType:
    """``pytest.importorskip`` with a reason that says how to install the library."""
    reason = f"{module} is not installed (pip install {install}; see docs/ecosystem.md)"
    return pytest.importorskip(module, reason=reason)


def load_example(name: str) -> ModuleType:
    """Import ``examples/<name>.py`` as the top-level module ``<name>``.

    The folder is not a package; it goes on ``sys.path`` (which spawned worker processes inherit), so a worker
    can unpickle the example's functions by name (TorchRL's ``ParallelEnv`` sends its env factories that way).
    """
    if str(EXAMPLES) not in sys.path:
        sys.path.insert(0, str(EXAMPLES))
    return importlib.import_module(name)


# --------------------------------------------------------------------------- Tianshou
@pytest.mark.slow
@pytest.mark.parametrize("flags", [[], ["--subproc", "--render"]], ids=["dummy", "subproc-render"])
def test_tianshou_dqn_runs_without_invalid_actions(flags):
    need("tianshou", "tianshou")
    out = load_example("tianshou_dqn").main(["--steps", "300", *flags])
    assert out["replications"] > 0 and out["fallbacks"] == 0 and out["invalid"] == 0
    assert out["updates"] > 0  # it trained, across replication ends
    if "--subproc" in flags:
        assert out["frames"] > 0  # a rendered replication
    else:
        assert out["decisions"] >= 300


def test_tianshou_counter_counts_an_invalid_action():
    need("tianshou", "tianshou")
    import warehouse_marl

    counter = load_example("tianshou_dqn").InvalidActionCounter(warehouse_marl.env(scenario="S1A2"))
    counter.reset(seed=0)
    mask = counter.observe(counter.agent_selection)["action_mask"]
    counter.step(int(np.flatnonzero(mask)[0]))  # valid
    counter.step(int(np.flatnonzero(mask)[0]))  # the same task again: taken, so invalid
    assert (counter.decisions, counter.invalid) == (2, 1)


# --------------------------------------------------------------------------- TorchRL
@pytest.mark.slow
@pytest.mark.parametrize("api, workers", [("parallel", "0"), ("aec", "0"), ("aec", "2")],
                         ids=["parallel-serial", "aec-serial", "aec-parallelenv"])
def test_torchrl_collector_runs_without_invalid_actions(api, workers):
    need("torchrl", "torchrl")
    out = load_example("torchrl_collector").main(["--steps", "300", "--api", api, "--workers", workers])
    assert out["frames"] >= 300 and out["decisions"] > 0 and out["outside_mask"] == 0
    assert out["invalid"] == out["clashes"]  # Parallel env: AMRs asking together may pick one task
    if api == "aec":
        assert out["invalid"] == 0  # one AMR at a time: nothing to clash with
    assert out["episodes"] > 0  # the collector crossed a replication's end (where TorchRL used to fail)


# --------------------------------------------------------------------------- SuperSuit + SB3
@pytest.mark.slow
def test_supersuit_maskable_ppo_runs_without_invalid_actions():
    need("supersuit", "supersuit")
    out = load_example("supersuit_maskable_ppo").main(["--steps", "512"])
    assert out["timesteps"] >= 512 and out["decisions"] > 0
    assert out["outside_mask"] == 0 and out["invalid"] == out["clashes"]


@pytest.mark.parametrize(
    "library, install, example, wrapper",
    [
        ("supersuit", "supersuit", "supersuit_maskable_ppo", "InvalidActionCounter"),
        ("agilerl", "agilerl==2.58.0 peft", "agilerl_ippo", "AgileRLInfos"),
    ],
)
def test_parallel_counters_tell_outside_mask_from_clash(library, install, example, wrapper):
    need(library, install)
    import warehouse_marl

    env = warehouse_marl.parallel_env(scenario="S1A2", obs_format="box")
    counter = getattr(load_example(example), wrapper)(env)
    _, infos = counter.reset(seed=0)
    acting = [agent for agent, info in infos.items() if info["acting"]]
    assert len(acting) == 2  # at t = 0 both AMRs are idle and ask together
    slot = int(np.flatnonzero(np.asarray(infos[acting[0]]["action_mask"])[:-1])[0])
    counter.step({agent: slot for agent in env.agents})  # both pick one task: the later AMR clashes
    assert (counter.decisions, counter.outside_mask, counter.invalid, counter.clashes) == (2, 0, 1, 1)
    wait = env.action_space(env.possible_agents[0]).n - 1
    _, infos = counter.reset(seed=0)
    counter.step({agent: wait for agent in env.agents})  # acting AMRs that wait: outside their masks, invalid
    assert (counter.outside_mask, counter.invalid, counter.clashes) == (2, 3, 1)


# --------------------------------------------------------------------------- the rows that need no trainer
@pytest.mark.slow
@pytest.mark.parametrize("row", ["pettingzoo", "sb3", "play"])
def test_check_ecosystem_rows(row):
    need({"pettingzoo": "pettingzoo", "sb3": "sb3_contrib", "play": "pygame"}[row], "'.[rl,render]'")
    out = load_example("check_ecosystem").main(["--rows", row])
    assert not out[row].startswith("skipped")


@pytest.mark.slow
def test_check_ecosystem_ray_row():
    need("ray", "ray")
    out = load_example("check_ecosystem").main(["--rows", "ray"])
    assert "== evaluate(workers=1)" in out["ray"]


# --------------------------------------------------------------------------- Box-only wrappers
def test_pettingzoo_box_wrappers_pass_the_api_tests():
    pytest.importorskip("pettingzoo.utils.wrappers.frame_stack", reason=PZ_WRAPPERS)
    out = load_example("box_wrappers").main(["--library", "pettingzoo", "--steps", "100"])
    assert {"FrameStackV3", "AgentIndicatorV1", "BlackDeathParallelV4"} <= set(out)
    assert all(decisions > 0 and invalid == 0 for decisions, invalid in out.values())


@pytest.mark.slow
def test_supersuit_box_wrappers_pass_the_api_tests():
    need("supersuit", "supersuit")
    out = load_example("box_wrappers").main(["--library", "supersuit", "--steps", "100"])
    assert len(out) == 13 and all(decisions > 0 and invalid == 0 for decisions, invalid in out.values())


def test_box_wrappers_refuse_the_dict_observation():
    """The reason for ``obs_format="box"``: the wrappers check for a Box and refuse the default Dict."""
    pytest.importorskip("pettingzoo.utils.wrappers.frame_stack", reason=PZ_WRAPPERS)
    from pettingzoo.utils.wrappers import FrameStackV3

    import warehouse_marl

    with pytest.raises((AssertionError, TypeError, ValueError)):
        FrameStackV3(warehouse_marl.env(scenario="S1A2"), stack_size=3)


# --------------------------------------------------------------------------- RLlib
@pytest.mark.slow
@pytest.mark.parametrize("api", ["parallel", "aec"])
def test_rllib_ppo_masking_runs_without_invalid_actions(api):
    need("ray.rllib", '"ray[rllib]"')
    out = load_example("rllib_ppo_masking").main(["--steps", "400", "--api", api])
    assert out["iterations"] >= 1 and out["decisions"] > 0 and out["episodes"] > 0
    assert out["outside_mask"] == 0 and out["invalid"] == out["clashes"]
    if api == "aec":
        assert out["fallbacks"] == 0  # one AMR at a time: nothing to clash with


# --------------------------------------------------------------------------- AgileRL
@pytest.mark.slow
def test_agilerl_ippo_runs_without_invalid_actions():
    need("agilerl", "agilerl==2.58.0 peft, then the package with --no-deps")
    out = load_example("agilerl_ippo").main(["--steps", "300"])
    assert out["decisions"] > 0 and out["learn_steps"] > 0 and out["episodes"] > 0
    assert out["outside_mask"] == 0 and out["invalid"] == out["clashes"]
