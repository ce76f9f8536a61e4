"""How often each driver of the dispatching agent reaches a pickup on held-out live requests.

The same episodes as the trainer's held-out evaluation
(``warehouse_marl.rl.train.evaluate_on_requests``): every dispatch request of
STD replications on the first ``--seeds`` dev seeds of each scenario (requests
whose AMR already stands on a pickup need no rollout and are not counted),
each rolled out in the dispatching-agent env by:

- ``shortest``: the shortest-path expert, blind to other AMRs;
- ``safe``: the shortest-path expert that never steps into a conflict one step ahead;
- ``planner``: the space-time planner (best conflict-free path, paper's return);
- ``planner-traffic``: the planner with the cpu recipe's traffic penalty (0.15 per step within 4 ft);
- ``paper-dqn`` (with ``--dqn``; needs torch): the shipped model of the map, greedy;
- ``paper-dqn-shield`` (with ``--dqn``): the same model behind the one-step
  conflict shield (the best action by its Q-values that does not run into an
  active AMR next step).

The planner's rate is the ceiling for a DQN that learns from it: what is left
are requests with no conflict-free path to a pickup within 100 steps.

``--skip 10`` leaves out the first 10 dev seeds, the ones training evaluates
on: a model kept as the best of those evaluations (``train --keep-best``) is
then judged on requests its selection never saw.

Usage::

    python benchmarks/expert_success.py              # 10 dev seeds per scenario, like training
    python benchmarks/expert_success.py --seeds 30 --dqn
    python benchmarks/expert_success.py --seeds 20 --skip 10 --dqn   # dev seeds 11-30 only
"""

from __future__ import annotations

import argparse

from warehouse_marl.core import TRAINING_NEAR_PENALTY
from warehouse_marl.core.scenarios import get_scenario, scenario_ids
from warehouse_marl.core.seeds import seeds_for
from warehouse_marl.envs.dispatch import EnvCache
from warehouse_marl.rl.held_out import evaluate_on_requests

DRIVERS = {
    "shortest": lambda env: env.expert_action(),
    "safe": lambda env: env.safe_expert_action(),
    "planner": lambda env: env.planner_action(),
    "planner-traffic": lambda env: env.planner_action(near_penalty=TRAINING_NEAR_PENALTY),
}


class Driver:
    """Rolls a hand-made driver out from a live request (the interface ``evaluate_on_requests`` expects)."""

    def __init__(self, act):
        self.act = act
        self.env_for = EnvCache(view="egocentric")

    def rollout(self, request) -> dict:
        env = self.env_for(request)
        env.reset(options={"request": request})
        while True:
            _, _, terminated, truncated, info = env.step(self.act(env))
            if terminated or truncated:
                return info


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10, help="dev seeds per scenario (default: 10)")
    parser.add_argument("--skip", type=int, default=0,
                        help="leave out the first SKIP dev seeds (training's held-out ones are the first 10)")
    parser.add_argument("--dqn", action="store_true",
                        help="also the shipped paper-dqn models, plain and shielded (needs torch)")
    args = parser.parse_args()
    if args.seeds < 1 or args.skip < 0:
        parser.error(f"--seeds must be >= 1 and --skip >= 0, got {args.seeds} and {args.skip}")
    drivers = dict(DRIVERS)
    if args.dqn:
        from warehouse_marl.policies.paper_dqn import GreedyDQN, models_dir

        models = {}

        def paper_dqn(scenario, shield=False):
            name = get_scenario(scenario).load_map().name
            if (name, shield) not in models:
                models[name, shield] = GreedyDQN.load(models_dir() / name, shield=shield)
            return models[name, shield]

        drivers["paper-dqn"] = paper_dqn
        drivers["paper-dqn-shield"] = lambda scenario: paper_dqn(scenario, shield=True)
    print(f"Live requests of STD replications, dev seeds {args.skip + 1}-{args.skip + args.seeds} per scenario")
    header = f"{'scenario':<9} {'driver':<16} {'requests':>8} {'success':>8} {'conflict':>8} {'timeout':>8} " \
             f"{'steps':>6} {'passes':>6}"
    print(header)
    print("-" * len(header))
    for scenario in scenario_ids():
        seeds = seeds_for(scenario, "dev", args.skip + args.seeds)[args.skip:]
        for name, act in drivers.items():
            driver = act(scenario) if name.startswith("paper-dqn") else Driver(act)
            r = evaluate_on_requests(driver, scenario, seeds)
            print(f"{scenario:<9} {name:<16} {r['requests']:>8} {r['success']:>8.1%} {r['conflict']:>8.1%} "
                  f"{r['timeout']:>8.1%} {r['mean_steps']:>6.1f} {r['passes']:>6.2f}", flush=True)


if __name__ == "__main__":
    main()
