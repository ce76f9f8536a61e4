"""How much of the rollout's gain is near-term traffic, and how much of it the hold features see.

1. **a rollout that sees traffic only H steps ahead**: every candidate is dispatched in a fork and STD runs
   with the traffic rules for H steps; the rest is a *traffic-free STD projection* on the request's
   traffic-free mission (``warehouse_marl.core.mission.mission_at``: each AMR, when free, takes the nearest
   unassigned pickup, nobody held), and the candidate
   with the least projected makespan is dispatched. H = 0 is the projection alone; the full rollout (H to the
   end) is ``make_policy("rollout")``. Mean makespan over STD's on the first ``--seeds`` dev seeds of S2A4.
2. **how well the hold features predict holds** (``CandidateEncoder``'s ``holds_approach``, ``holds_carry``,
   ``first_hold``: a free-flow collision check of a candidate's plan against the other AMRs' known plans, no
   fork): at the requests of STD replications on S2A4 dev seeds, for every candidate, whether the features
   predict a hold of the requester within its first 15 steps, against whether the requester is held before
   the first request at or after 15 steps in a fork that dispatches the candidate and runs STD.
3. **the hold features in a rule**: STD, but each candidate's approach (steps) plus W steps per predicted hold,
   the least dispatched (ties to the nearest); mean makespan over STD's on the first ``--seeds`` dev seeds.

Parts 1 and 2 fork in the pure-Python simulation (a few minutes).

Usage::

    python benchmarks/traffic_horizon.py [--seeds 30]
"""

from __future__ import annotations

import argparse

import numpy as np


def std_projection(request) -> np.ndarray:
    """Each candidate's makespan if the requester takes it and then STD dispatches the rest without traffic: on
    the request's traffic-free mission (:func:`~warehouse_marl.core.mission.mission_at`), every AMR, when free,
    takes the nearest unassigned pickup (ties to the lowest AMR, then task), scored by
    :func:`~warehouse_marl.core.mission.makespan_of`."""
    from warehouse_marl.core.mission import makespan_of, mission_at

    mission, amrs, ids = mission_at(request)
    me = int(np.flatnonzero(amrs == request.amr)[0])
    out = np.zeros(len(ids))
    for j in range(len(ids)):
        plan = [[] for _ in amrs]
        plan[me].append(j)
        free = mission.avail.astype(np.int64).copy()
        free[me] += mission.lead[me, j] + mission.service[j]
        left = [i for i in range(len(ids)) if i != j]
        while left:
            k = int(np.argmin(free))
            steps = mission.between[plan[k][-1], left] if plan[k] else mission.lead[k, left]
            i = left.pop(int(np.argmin(steps)))
            free[k] += steps.min() + mission.service[i]
            plan[k].append(i)
        out[j] = makespan_of(mission, plan)
    return out


def nearest_first(request, values) -> int:
    """The task with the least value, ties to the nearest pickup, then the lowest id."""
    approach = request.distances_to_pickups()
    return int(request.tasks.ids[np.lexsort((request.tasks.ids, approach, values))[0]])


class HorizonRollout:
    """The rollout with traffic for ``horizon`` steps, then the traffic-free STD projection (part 1)."""

    def __init__(self, horizon: int):
        self.horizon = horizon

    def __call__(self, request) -> int:
        if len(request.tasks.ids) == 1:
            return int(request.tasks.ids[0])
        if not self.horizon:
            return nearest_first(request, std_projection(request))
        values = []
        for task in request.tasks.ids.tolist():
            sim = request.fork()
            sim.dispatch(task)
            while sim.request is not None and sim.request.time < request.time + self.horizon:
                sim.dispatch(sim.std_choice())
            if sim.request is None:
                values.append(sim.metrics().makespan)
            else:
                later = sim.request
                values.append(std_projection(later)[int(np.flatnonzero(later.tasks.ids == sim.std_choice())[0])])
        return nearest_first(request, np.array(values))


class HoldRule:
    """STD with ``weight`` steps added per predicted hold (part 3)."""

    def __init__(self, weight: float):
        from warehouse_marl.envs.candidates import CandidateEncoder

        self.weight = weight
        self.encoder = CandidateEncoder(("approach", "holds_approach", "holds_carry"))

    def __call__(self, request) -> int:
        from warehouse_marl.envs.candidates import TIME_UNIT

        _, rows, _ = self.encoder.encode(request)
        return nearest_first(request, rows[:, 0] * TIME_UNIT + self.weight * (rows[:, 1] + rows[:, 2]))


def first_hold(request, task: int) -> int | None:
    """Sub-steps to the requester's first hold after dispatching ``task`` then STD, up to the first request at or
    after 15 steps (``None``: none by then)."""
    sim = request.fork()
    sim.dispatch(task)
    while True:
        held = [e for e in sim.events if e[3] == "hold" and request.amr in (e[1], e[2])]
        if held or sim.request is None or sim.request.time >= request.time + 15:
            break
        sim.dispatch(sim.std_choice())
    return held[0][0] - request.time * request.config.speed_cells if held else None


def main() -> None:
    """Print the three parts."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=30, help="dev seeds per scenario (default: 30)")
    args = parser.parse_args()
    from warehouse_marl.core.scenarios import get_scenario
    from warehouse_marl.core.seeds import seeds_for
    from warehouse_marl.envs.candidates import CANDIDATE_FEATURES, TIME_UNIT, CandidateEncoder
    from warehouse_marl.policies import make_policy

    std = {}
    for sid in ("S1A2", "S2A3", "S2A4"):
        scenario = get_scenario(sid)
        std[sid] = np.mean([scenario.simulation(s).run_std().makespan for s in seeds_for(sid, "dev", args.seeds)])

    def ratio(sid, policy) -> float:
        scenario = get_scenario(sid)
        return np.mean([scenario.run(policy, s).makespan for s in seeds_for(sid, "dev", args.seeds)]) / std[sid]

    print(f"1. S2A4, mean makespan / STD's, first {args.seeds} dev seeds: traffic simulated H steps, then a "
          "traffic-free STD projection")
    cells = [f"H = {h} {ratio('S2A4', HorizonRollout(h)):.4f}" for h in (0, 15, 30, 60, 120)]
    print("   " + ", ".join(cells) + f", to the end (rollout) {ratio('S2A4', make_policy('rollout')):.4f}")

    encoder = CandidateEncoder()
    holds = CANDIDATE_FEATURES.index("holds_approach"), CANDIDATE_FEATURES.index("holds_carry")
    first = CANDIDATE_FEATURES.index("first_hold")
    predicted, actual = [], []
    scenario = get_scenario("S2A4")
    for seed in seeds_for("S2A4", "dev", max(args.seeds // 3, 1)):
        sim = scenario.simulation(seed)
        while sim.request is not None:
            request = sim.request
            ids, rows, _ = encoder.encode(request)
            speed = request.config.speed_cells
            for k, task in enumerate(ids.tolist()):
                predicted.append(rows[k, holds[0]] + rows[k, holds[1]] > 0 and rows[k, first] * TIME_UNIT < 15)
                at = first_hold(request, task)
                actual.append(at is not None and at <= 15 * speed)
            sim.dispatch(sim.std_choice())
    predicted, actual = np.array(predicted), np.array(actual)
    print(f"2. S2A4, {len(actual)} candidates of STD replications on {max(args.seeds // 3, 1)} dev seeds: held within "
          f"15 steps {actual.mean():.1%}; predicted {predicted.mean():.1%}; of the predicted, held "
          f"{actual[predicted].mean():.1%}; of the not predicted, held {actual[~predicted].mean():.1%}")

    print(f"3. mean makespan / STD's, first {args.seeds} dev seeds: STD + W steps per predicted hold")
    for sid in ("S1A2", "S2A3", "S2A4"):
        cells = [f"W = {w} {ratio(sid, HoldRule(w)):.4f}" for w in (15, 30, 60)]
        print(f"   {sid}: " + ", ".join(cells))


if __name__ == "__main__":
    main()
