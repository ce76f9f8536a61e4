"""Box-only observation wrappers (PettingZoo's and SuperSuit's) on the envs' ``obs_format="box"``.

What it shows: the observation wrappers that take a Box observation, and refuse a Dict one, work on both
envs once the observation is the bare feature vector and the action mask lives in
``infos[agent]["action_mask"]`` (``obs_format="box"``). Each wrapped env passes PettingZoo's ``api_test``
(AEC) or ``parallel_api_test`` (Parallel), and then plays a short masked random rollout that reads the masks
from the infos and checks that no action was invalid.

* PettingZoo's own (1.28): ``FrameStackV3``, ``DtypeObservationV1``, ``FlattenObservationV1``,
  ``AgentIndicatorV1`` on the AEC env; their Parallel forms and ``BlackDeathParallelV4`` on the Parallel env.
* SuperSuit's (``--library supersuit``): ``frame_stack_v1``, ``dtype_v0``, ``normalize_obs_v0``,
  ``flatten_v0``, ``agent_indicator_v0``, ``observation_lambda_v0`` on both envs. Two SuperSuit 3.11 bugs:
  ``agent_indicator_v0`` writes ``max(high)`` into a slot it bounds by ``min(high)``, which is out of bounds
  for a Box whose bounds differ per entry (ours: the time features reach ``max_steps / 1000``), so it goes
  after ``normalize_obs_v0`` here (PettingZoo's ``AgentIndicatorV1`` has no such problem); and
  ``black_death_v3`` ends an episode only when every agent is terminated *and* truncated, so on an env whose
  episodes terminate it steps past the end. No AMR leaves before the end, so black death is not needed; if a
  pipeline insists, PettingZoo's ``BlackDeathParallelV4`` works.

With the default ``obs_format="dict"`` the same wrappers raise (they check for a Box); a per-key
``supersuit.observation_lambda_v0`` is the other way (shown last). Image observations are channels-first
(``(8, height, width)``, right for SB3's CNNs); SuperSuit's image wrappers (``resize``, ``color_reduction``)
assume channels-last, so they are not for ``obs_type="image"``.

Install: PettingZoo comes with the package; SuperSuit is ``pip install supersuit``.

Run::

    python examples/box_wrappers.py                      # PettingZoo's wrappers
    python examples/box_wrappers.py --library supersuit  # SuperSuit's
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable, Sequence

import numpy as np
from pettingzoo.test import api_test, parallel_api_test

import warehouse_marl


def pettingzoo_wrappers() -> dict[str, tuple[str, Callable]]:
    """``{name: (api, wrap)}`` for PettingZoo's Box wrappers; ``wrap`` takes the env of that API."""
    import numpy as _np
    from pettingzoo.utils import wrappers as w

    return {
        "FrameStackV3": ("aec", lambda env: w.FrameStackV3(env, stack_size=3)),
        "DtypeObservationV1": ("aec", lambda env: w.DtypeObservationV1(env, _np.float64)),
        "FlattenObservationV1": ("aec", lambda env: w.FlattenObservationV1(env)),
        "AgentIndicatorV1": ("aec", lambda env: w.AgentIndicatorV1(env)),
        "DtypeObservationParallelV1": ("parallel", lambda env: w.DtypeObservationParallelV1(env, _np.float64)),
        "AgentIndicatorParallelV1": ("parallel", lambda env: w.AgentIndicatorParallelV1(env)),
        "BlackDeathParallelV4": ("parallel", lambda env: w.BlackDeathParallelV4(env)),
    }


def supersuit_wrappers() -> dict[str, tuple[str, Callable]]:
    """``{name: (api, wrap)}`` for SuperSuit's Box wrappers, each on both APIs (not ``black_death_v3``: see above)."""
    import supersuit as ss

    both = {
        "frame_stack_v1": lambda env: ss.frame_stack_v1(env, 3),
        "dtype_v0": lambda env: ss.dtype_v0(env, np.float64),
        "normalize_obs_v0": lambda env: ss.normalize_obs_v0(env),
        "flatten_v0": lambda env: ss.flatten_v0(env),
        # SuperSuit bounds the indicator by min(high) but writes max(high): on a Box whose bounds differ per
        # entry (ours: the time features reach max_steps / 1000) that is out of bounds. Normalise first.
        "agent_indicator_v0 (after normalize_obs_v0)": lambda env: ss.agent_indicator_v0(ss.normalize_obs_v0(env)),
        "observation_lambda_v0": lambda env: ss.observation_lambda_v0(env, lambda obs, space: obs * 2.0,
                                                                      lambda space: _doubled(space)),
    }
    out = {}
    for name, wrap in both.items():
        out[f"{name} (AEC)"] = ("aec", wrap)
        out[f"{name} (Parallel)"] = ("parallel", wrap)
    return out


def _doubled(space):
    import gymnasium

    return gymnasium.spaces.Box(space.low * 2.0, space.high * 2.0, space.shape, space.dtype)


def masked_rollout(env, api: str, steps: int, seed: int) -> tuple[int, int]:
    """Play ``steps`` masked random actions; ``(decisions, invalid)``. The mask comes from the infos with
    ``obs_format="box"``, from the observation with a Dict observation (the one AEC row on ``"dict"``).

    In the Parallel env the AMRs asking at one epoch get distinct tasks (there are at least as many tasks
    as AMRs asking until the last ones), so every invalid action would be a wrong mask, not a clash.
    """
    rng = np.random.default_rng(seed)
    decisions = invalid = 0
    if api == "aec":
        env.reset(seed=seed)
        for _ in range(steps):
            if not env.agents:
                env.reset()
            agent = env.agent_selection
            obs, _, terminated, truncated, info = env.last()
            if terminated or truncated:
                env.step(None)
                continue
            mask = obs["action_mask"] if isinstance(obs, dict) else info["action_mask"]
            env.step(int(rng.choice(np.flatnonzero(mask))))
            decisions += 1
            invalid += int(env.infos[agent]["invalid_action"])
        return decisions, invalid
    _, infos = env.reset(seed=seed)
    for _ in range(steps):
        if not env.agents:
            _, infos = env.reset()
        acting = [a for a in env.agents if infos[a]["acting"]]
        actions = {a: int(rng.choice(np.flatnonzero(infos[a]["action_mask"]))) for a in env.agents}
        if acting:  # the AMRs asking together get distinct tasks, so no clash can make one invalid
            free = rng.permutation(np.flatnonzero(infos[acting[0]]["action_mask"]))
            actions.update({a: int(task) for a, task in zip(acting, free)})
        _, _, _, _, infos = env.step(actions)
        decisions += len(acting)
        invalid += sum(int(infos[a]["invalid_action"]) for a in acting)
    return decisions, invalid


def main(argv: Sequence[str] | None = None) -> dict:
    """Check every wrapper; returns ``{wrapper: (decisions, invalid)}`` (the smoke test reads it)."""
    parser = argparse.ArgumentParser(description="Box-only PettingZoo/SuperSuit wrappers on obs_format='box'.")
    parser.add_argument("--library", choices=("pettingzoo", "supersuit"), default="pettingzoo",
                        help="whose wrappers to check")
    parser.add_argument("--scenario", default="S1A2", help="scenario id or name (default: S1A2, the smallest)")
    parser.add_argument("--steps", type=int, default=200, help="steps of the masked random rollout per wrapper")
    args = parser.parse_args(argv)

    wrappers = pettingzoo_wrappers() if args.library == "pettingzoo" else supersuit_wrappers()
    results = {}
    for name, (api, wrap) in wrappers.items():
        make = warehouse_marl.env if api == "aec" else warehouse_marl.parallel_env
        env = wrap(make(scenario=args.scenario, obs_format="box"))
        if api == "aec":
            api_test(env, num_cycles=50)
        else:
            parallel_api_test(env, num_cycles=50)
        results[name] = masked_rollout(env, api, args.steps, seed=0)
        print(f"{name}: api test passed; {results[name][0]} decisions, {results[name][1]} invalid")
    if args.library == "supersuit":  # the Dict observation, one key at a time
        import supersuit as ss

        env = ss.observation_lambda_v0(
            warehouse_marl.env(scenario=args.scenario),
            lambda obs, space: {**obs, "observation": obs["observation"] * 2.0},
            lambda space: _dict_doubled(space),
        )
        api_test(env, num_cycles=50)
        name = "observation_lambda_v0 (AEC, obs_format='dict', one key)"
        results[name] = masked_rollout(env, "aec", args.steps, seed=0)
        print(f"{name}: api test passed; {results[name][0]} decisions, {results[name][1]} invalid")
    bad = {name: r for name, r in results.items() if r[0] == 0 or r[1] > 0}
    assert not bad, f"no decision or an invalid action under {bad}"
    return results


def _dict_doubled(space):
    import gymnasium

    return gymnasium.spaces.Dict({**space.spaces, "observation": _doubled(space["observation"])})


if __name__ == "__main__":
    main(sys.argv[1:])
