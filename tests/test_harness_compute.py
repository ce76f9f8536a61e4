"""Compute per decision, as the harness measures it from the parent's side: counted per decision, CPU against wall.

Each policy here picks the lowest unassigned task id (FCFS) and burns, sleeps or does nothing on top, on S1A2-v0
(20 tasks: about 20 decisions a replication). What is asserted is the ordering of the measures (a policy that
burns CPU shows it, one that sleeps shows wall time and not CPU), with loose thresholds.
"""

from __future__ import annotations

import textwrap

import pytest

from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation import Limits, run_policy_file
from warehouse_marl.evaluation.compute import COMPUTE_FIELDS
from warehouse_marl.evaluation.harness import scenario_compute

FAST = Limits(decision_s=5.0, setup_s=60.0, total_s=300.0)
SCENARIO = "S1A2-v0"

_POLICY = '''
import time


class Policy:
    def __call__(self, request):
        {body}
        return int(request.tasks.ids.min())


def make_policy(weights_path=None):
    return Policy()
'''

BODIES = {
    "trivial": "pass",
    "burn": "end = time.process_time() + 0.02\n        while time.process_time() < end:\n            pass",
    "sleep": "time.sleep(0.02)",
}


def _run(tmp_path, kind: str, seeds=(1,)):
    path = tmp_path / f"{kind}.py"
    path.write_text(textwrap.dedent(_POLICY).replace("{body}", BODIES[kind]))
    return run_policy_file(path, [get_scenario(SCENARIO)], [list(seeds)], limits=FAST, progress=False)


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    folder = tmp_path_factory.mktemp("compute")
    return {kind: _run(folder, kind, (1, 2) if kind == "trivial" else (1,)) for kind in BODIES}


def test_compute_counts_every_decision(results):
    for result in results.values():
        assert len(result.compute) == 1
        summary = result.compute[0]
        assert tuple(summary) == COMPUTE_FIELDS
        assert summary["decisions"] == sum(row["decisions"] for row in result.per_replication[0]) > 0
        assert all(field not in row for row in result.per_replication[0] for field in ("cpu_ms", "wall_ms"))


def test_burning_cpu_shows_in_cpu_time(results):
    burn, trivial = results["burn"].compute[0], results["trivial"].compute[0]
    assert burn["cpu_ms_median"] >= 15
    assert trivial["cpu_ms_median"] < 10 < burn["cpu_ms_median"]
    assert burn["wall_ms_median"] >= burn["cpu_ms_median"] * 0.9


def test_sleeping_shows_in_wall_time_not_cpu(results):
    sleep = results["sleep"].compute[0]
    assert sleep["wall_ms_median"] >= 15
    assert sleep["wall_ms_median"] > 3 * sleep["cpu_ms_median"]


def test_scenario_compute_groups_by_scenario():
    times = [([1.0, 2.0], [2.0, 3.0]), ([3.0], [4.0]), ([5.0, 7.0], [6.0, 8.0])]
    first, second = scenario_compute(times, [2, 1])
    assert first["decisions"] == 3 and first["cpu_ms_median"] == 2.0 and first["wall_ms_median"] == 3.0
    assert second["decisions"] == 2 and second["cpu_ms_median"] == 6.0
