"""Held-out evaluation of a greedy DQN on live dispatch requests (training runs and model soups).

The greedy DQN answers the live dispatch requests of STD replications on
``dev`` seeds (never official ones); its success rate there is what
``paper-dqn`` will meet in the simulator. The replications go on with STD's
choices, so every model is scored on the same requests.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Iterable

from warehouse_marl.core.dispatch_state import task_at_agent
from warehouse_marl.core.scenarios import get_scenario

if TYPE_CHECKING:
    from warehouse_marl.rl.greedy import GreedyDQN


def evaluate_on_requests(greedy: GreedyDQN, scenario_id: str, seeds: Iterable[int]) -> dict:
    """Answer the live requests of STD replications with the greedy DQN; outcome rates.

    Requests whose AMR already stands on a pickup need no rollout and are not counted.

    Args:
        greedy: The model, or anything with its :meth:`~GreedyDQN.rollout`.
        scenario_id: The scenario whose replications are run.
        seeds: The replications' seeds (dev seeds).

    Returns:
        ``{"requests", "success", "conflict", "timeout", "mean_steps", "passes"}``: the requests answered, the
        share of each outcome, and the mean steps and traffic passes per rollout.
    """
    scenario = get_scenario(scenario_id)
    counts = {"success": 0, "conflict": 0, "timeout": 0}
    steps = passes = 0
    for seed in seeds:
        sim = scenario.simulation(seed)
        while sim.request is not None:
            request = sim.request
            if task_at_agent(request) is None:
                info = greedy.rollout(request)
                counts[info["outcome"]] += 1
                steps += info["steps"]
                passes += info["traffic"]
            sim.dispatch(sim.std_choice())
    total = sum(counts.values())
    rates = {k: v / max(total, 1) for k, v in counts.items()}
    return {"requests": total, **rates, "mean_steps": steps / max(total, 1), "passes": passes / max(total, 1)}


def rounded_rates(result: dict) -> dict:
    """An evaluation's rates rounded to 4 places, as ``eval.csv`` and ``config.json`` hold them."""
    return {k: round(v, 4) if isinstance(v, float) else v for k, v in result.items()}
