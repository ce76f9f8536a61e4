"""The shipped IPPO and MAPPO dispatchers: ``make_policy("ippo")`` and ``make_policy("mappo")``, one model per track."""

from __future__ import annotations

import dataclasses

import pytest

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.policies import make_policy


@pytest.mark.parametrize("algo", ["ippo", "mappo"])
def test_the_shipped_policy_answers_each_track_with_its_own_model(algo):
    policy = make_policy(algo)
    assert policy.name == algo and policy.lifelong is not None
    batch = get_scenario("S2A4")
    assert batch.run(policy, seed=5).delivered == 20
    assert policy.paper.decisions == 20 and policy.lifelong.decisions == 0
    lifelong = get_scenario("S2A4-P85")
    short = dataclasses.replace(lifelong, config=dataclasses.replace(lifelong.config, horizon=400, warmup=100))
    short.run(policy, seed=5)
    assert policy.lifelong.decisions > 0 and policy.decisions == policy.paper.decisions + policy.lifelong.decisions
