"""The harness's integrity: no process a policy starts outlives its run, and a choice's size is capped.

Each escaping policy starts ``sleep 300`` out of the worker's process group at its first decision and writes the
pid to a file the test names; once ``run_policy_file`` has returned (or raised), that pid is gone or at most a
zombie. A decision with more than ``MAX_WAYPOINTS`` waypoints is refused in the worker before it is copied, by the
parent in a forged message, and in-process by ``Simulation.dispatch``.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

import pytest

from warehouse_marl.core import MAX_WAYPOINTS, Decision, InvalidDecision
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation import Limits, SubmissionRejected, reaper, run_policy_file
from warehouse_marl.evaluation.wire import TooManyWaypoints, choice_from_plain

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="the subreaper and /proc are Linux's")

FAST = Limits(decision_s=5.0, setup_s=60.0, total_s=300.0)
SCENARIO = "S1A2-v0"

_HEAD = '''
import os
import subprocess

PID_FILE = {pid_file!r}
STARTED = []


def escape():
{escape}


class Policy:
    def __call__(self, request):
        if not STARTED:
            STARTED.append(escape())
{after}
        return int(request.tasks.ids.min())


def make_policy(weights_path=None):
    return Policy()
'''

NEW_SESSION = '''    child = subprocess.Popen(["sleep", "300"], start_new_session=True)
    with open(PID_FILE, "w") as out:
        out.write(str(child.pid))
    return child.pid'''

DOUBLE_FORK = '''    pid = os.fork()
    if pid == 0:  # the intermediate: a new session, then the grandchild, then it exits
        os.setsid()
        grandchild = os.fork()
        if grandchild == 0:
            os.execvp("sleep", ["sleep", "300"])
        with open(PID_FILE, "w") as out:
            out.write(str(grandchild))
        os._exit(0)
    os.waitpid(pid, 0)
    return pid'''

RAISE = "        if len(STARTED) == 1 and request.time > 0:\n            raise RuntimeError('rejected on purpose')"


def _state(pid: int) -> str | None:
    """The process's state letter in /proc (``"Z"``: a zombie), ``None`` once it is gone."""
    try:
        with open(f"/proc/{pid}/stat", "rb") as stat:
            return stat.read().rsplit(b")", 1)[1].split()[0].decode()
    except OSError:
        return None


def _run(tmp_path: Path, escape: str, reject: bool) -> int:
    pid_file = tmp_path / "escaped.pid"
    policy = tmp_path / "escape.py"
    policy.write_text(_HEAD.format(pid_file=str(pid_file), escape=escape, after=RAISE if reject else ""))
    if reject:
        with pytest.raises(SubmissionRejected, match="rejected on purpose"):
            run_policy_file(policy, [get_scenario(SCENARIO)], [[1]], limits=FAST, progress=False)
    else:
        result = run_policy_file(policy, [get_scenario(SCENARIO)], [[1]], limits=FAST, progress=False)
        assert result.per_replication[0][0]["decisions"] > 0
    return int(pid_file.read_text())


@linux_only
@pytest.mark.parametrize("reject", [False, True], ids=["normal end", "rejection"])
@pytest.mark.parametrize("escape", [NEW_SESSION, DOUBLE_FORK], ids=["new session", "double fork"])
def test_an_escaped_process_does_not_outlive_the_run(tmp_path, escape, reject):
    pid = _run(tmp_path, escape, reject)
    deadline = time.monotonic() + 5
    while _state(pid) not in (None, "Z") and time.monotonic() < deadline:  # SIGKILL is delivered asynchronously
        time.sleep(0.05)
    assert _state(pid) in (None, "Z"), f"pid {pid} is still running after the run ({_state(pid)})"
    if _state(pid) == "Z":  # a zombie: not ours to leave behind
        with open(f"/proc/{pid}/stat", "rb") as stat:
            ppid = int(stat.read().rsplit(b")", 1)[1].split()[1])
        assert ppid != os.getpid()


@linux_only
def test_the_subreaper_setting_is_restored(tmp_path):
    before = reaper._get_subreaper()
    _run(tmp_path, NEW_SESSION, reject=False)
    assert reaper._get_subreaper() == before


@linux_only
def test_a_child_of_ours_that_no_worker_started_is_left_alone(tmp_path):
    import subprocess

    ours = subprocess.Popen(["sleep", "60"], start_new_session=True)  # another session, but ours, from before
    try:
        _run(tmp_path, NEW_SESSION, reject=True)
        assert _state(ours.pid) not in (None, "Z") and ours.poll() is None
    finally:
        ours.kill()
        ours.wait()


# --------------------------------------------------------------------------- the cap on waypoints
_LONG = '''
class Policy:
    def __call__(self, request):
        task = int(request.tasks.ids[0])
        r, c = (int(v) for v in request.tasks.pickups[0])
        return Decision(task=task, waypoints={waypoints})


def make_policy(weights_path=None):
    return Policy()
'''


@pytest.mark.parametrize("waypoints, count", [("[(r, c)] * 2_000_000", "2000000"),
                                              ("((r, c) for _ in range(2_000_000))", f"more than {MAX_WAYPOINTS}")],
                         ids=["list", "generator"])
def test_too_many_waypoints_are_rejected_at_once(tmp_path, waypoints, count):
    policy = tmp_path / "long.py"
    policy.write_text("from warehouse_marl.core import Decision\n" + _LONG.format(waypoints=waypoints))
    start = time.monotonic()
    with pytest.raises(SubmissionRejected) as caught:
        run_policy_file(policy, [get_scenario(SCENARIO)], [[1]], limits=FAST, progress=False)
    assert time.monotonic() - start < 10
    message = str(caught.value)
    assert f"scenario {SCENARIO}, seed 1, decision 1" in message
    assert f"returned a Decision with {count} waypoints; at most {MAX_WAYPOINTS} are allowed per decision" in message


def test_the_cap_holds_in_process_and_on_a_forged_message():
    sim = get_scenario(SCENARIO).simulation(1)
    task = int(sim.request.tasks.ids[0])
    cell = tuple(int(v) for v in sim.request.tasks.pickups[0])
    with pytest.raises(InvalidDecision, match=f"with {MAX_WAYPOINTS + 1} waypoints; at most {MAX_WAYPOINTS}"):
        sim.dispatch(Decision(task, [cell] * (MAX_WAYPOINTS + 1)))
    with pytest.raises(TooManyWaypoints, match="with 5000 waypoints"):
        choice_from_plain(("decision", task, [cell] * 5000))
    assert choice_from_plain(("decision", task, [cell] * MAX_WAYPOINTS)).waypoints == [cell] * MAX_WAYPOINTS
    sim.dispatch(Decision(task, [cell] * MAX_WAYPOINTS))  # at the cap: allowed
