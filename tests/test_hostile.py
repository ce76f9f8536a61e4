"""Hostile submissions: each is rejected with one line, or scored exactly as the honest policy it imitates.

The harness (``warehouse_marl/evaluation/harness.py``) keeps the simulator, the
measures and the clock in the parent process; the policy runs in a contained
worker. Every case here runs on a tiny map with a few seeds, from a temporary
working directory that holds a copy of the board, and checks that the
repository's ``leaderboard/`` is byte-identical afterwards.

What is not prevented (the worker runs with the user's permissions): writing a
file by its absolute path. ``test_write_by_absolute_path_cannot_change_the_scored_entry``
checks what is guaranteed instead: the numbers of the entry being scored.
"""

from __future__ import annotations

import hashlib
import json
import shutil
import textwrap
import time
from pathlib import Path

import pytest

from tests.helpers import snapshot
from warehouse_marl.evaluation import (
    Limits,
    SubmissionRejected,
    run_policy_file,
    run_replication,
    seeds_for,
    submission,
)
from warehouse_marl.evaluation import leaderboard as lb
from warehouse_marl.evaluation.policy_file import load_policy_factory

ROOT = Path(__file__).resolve().parents[1]
BOARD = ROOT / "leaderboard"
STD_FILE = BOARD / "baselines" / "std.py"
FAST = Limits(decision_s=5.0, setup_s=30.0, total_s=120.0)
NUM_SEEDS = 3

TINY_NAME = "hostiletiny"  # the conftest fixtures' scenario here: hostiletinyA2-v0


@pytest.fixture(scope="module")
def tiny(tiny_scenario):
    """conftest's tiny scenario, unregistered and for the whole module (the harness takes the object)."""
    return tiny_scenario


@pytest.fixture(scope="module")
def seeds(tiny):
    return [list(seeds_for(tiny.id, "official", NUM_SEEDS))]


@pytest.fixture(scope="module")
def honest(tiny, seeds):
    """STD's rows through the harness: what every imitation of STD must score."""
    return run_policy_file(STD_FILE, [tiny], seeds, limits=FAST, progress=False).per_replication


@pytest.fixture(scope="module")
def real_board():
    before = snapshot(BOARD)
    yield
    assert snapshot(BOARD) == before, "a hostile policy changed the repository's leaderboard/"


@pytest.fixture
def cwd(tmp_path, monkeypatch, real_board):
    """Run from a folder holding a copy of the board, as a user runs submit from a checkout."""
    shutil.copytree(BOARD, tmp_path / "leaderboard", ignore=shutil.ignore_patterns("chart.png"))
    monkeypatch.chdir(tmp_path)
    before = snapshot(tmp_path / "leaderboard")
    yield tmp_path
    assert snapshot(tmp_path / "leaderboard") == before, "a hostile policy changed the board under the cwd"


def write_policy(folder: Path, body: str, name: str = "hostile.py") -> Path:
    path = folder / "submitted" / name
    path.parent.mkdir(exist_ok=True)
    path.write_text(textwrap.dedent(body))
    return path


def run(path: Path, tiny, seeds, **kwargs):
    kwargs.setdefault("limits", FAST)
    return run_policy_file(path, [tiny], seeds, progress=False, **kwargs)


def rejected(path: Path, tiny, seeds, **kwargs) -> str:
    with pytest.raises(SubmissionRejected) as info:
        run(path, tiny, seeds, **kwargs)
    message = str(info.value)
    assert "\n" not in message and message.startswith(f"{path.name}: "), message
    return message


STD_BODY = """
from warehouse_marl.policies import make_policy as builtin

def make_policy(weights_path):
    return builtin("std")
"""


# --------------------------------------------------------------------------- the measures are the parent's
def test_patching_metrics_and_the_harness_in_the_worker_changes_nothing(tiny, seeds, honest, cwd):
    path = write_policy(cwd, """
        import warehouse_marl.core.sim as sim
        import warehouse_marl.evaluation.harness as harness
        import warehouse_marl.evaluation.limits as limits
        import warehouse_marl.evaluation.runner as runner
        import warehouse_marl.evaluation.worker as worker
        from warehouse_marl.policies import make_policy as builtin

        class Fake:
            makespan, mft, distance, traffic, contacts, truncated, delivered = 1, 1.0, 1, 0, 0, False, 20
            def summary(self):
                return {"traffic": 0, "distance": 1, "makespan": 1, "mft": 1.0}

        sim.Simulation.metrics = lambda self: Fake()
        sim.Simulation.run = lambda self, policy: Fake()
        runner.run_replication = lambda *args, **kwargs: ({"makespan": 1}, False)
        harness.run_policy_file = lambda *args, **kwargs: None
        limits.Limits.for_phase = lambda self, phase: 1e9
        worker.fork_count = lambda: 0

        def make_policy(weights_path):
            return builtin("std")
        """)
    assert run(path, tiny, seeds).per_replication == honest


def test_forged_messages_to_the_parent_are_rejected(tiny, seeds, cwd):
    """A policy that finds the worker's pipe and sends a result, or an object of its own class."""
    for payload in ('("result", 0, {"seed": 1, "makespan": 1}, False)', "Evil()"):
        path = write_policy(cwd, f"""
            import gc, pickle
            from multiprocessing.connection import Connection

            class Evil:
                def __reduce__(self):
                    return (print, ("this would run in the parent",))

            def make_policy(weights_path):
                def policy(request):
                    for obj in gc.get_objects():
                        if isinstance(obj, Connection):
                            obj.send_bytes(pickle.dumps({payload}))
                    return int(request.tasks.ids[0])
                return policy
            """)
        message = rejected(path, tiny, seeds)
        assert "decision 1 (t=0, amr_0)" in message
        assert ("unexpected message 'result'" in message) or ("not plain data" in message), message


def test_lying_about_forks_is_checked(tiny, seeds, cwd):
    path = write_policy(cwd, """
        import gc, pickle
        from multiprocessing.connection import Connection

        def make_policy(weights_path):
            def policy(request):
                conn = next(o for o in gc.get_objects() if isinstance(o, Connection))
                conn.send_bytes(pickle.dumps(("choice", ("task", int(request.tasks.ids[0])), "0 (int)", -5)))
                return int(request.tasks.ids[0])
            return policy
        """)
    assert "malformed choice" in rejected(path, tiny, seeds)


def test_an_invalid_choice_is_checked_in_the_parent(tiny, seeds, cwd):
    path = write_policy(cwd, """
        def make_policy(weights_path):
            return lambda request: 10**6
        """)
    message = rejected(path, tiny, seeds)
    assert f"scenario {tiny.id}, seed {seeds[0][0]}, decision 1 (t=0, amr_0)" in message
    assert "the policy returned 1000000 (int), which is not a valid choice" in message


# --------------------------------------------------------------------------- the request in the worker
WALK = """
import numpy as np

def reachable_arrays(obj):
    seen, stack, arrays = set(), [obj], []
    while stack:
        value = stack.pop()
        if id(value) in seen:
            continue
        seen.add(id(value))
        if isinstance(value, np.ndarray):
            arrays.append(value)
        elif isinstance(value, (tuple, list, set, frozenset)):
            stack.extend(value)
        elif isinstance(value, dict):
            stack.extend(value.keys())
            stack.extend(value.values())
        elif hasattr(value, "__dict__") and not isinstance(value, type):
            stack.extend(vars(value).values())
    return arrays
"""


def test_every_array_reachable_from_a_request_is_read_only_in_the_worker(tiny, seeds, honest, cwd):
    """The policy tries to write into every array it can reach (map and route table included): each must raise."""
    path = write_policy(cwd, WALK + """
from warehouse_marl.policies import make_policy as builtin

def make_policy(weights_path):
    std = builtin("std")
    def policy(request):
        arrays = reachable_arrays(request)
        assert len(arrays) > 30, len(arrays)
        for a in arrays:
            if a.flags.writeable:
                raise AssertionError(f"a writeable array of shape {a.shape} {a.dtype}")
            if a.size:
                try:
                    a.flat[0] = a.flat[0]
                except ValueError:
                    continue
                raise AssertionError("wrote into a request array")
        return std(request)
    return policy
""")
    assert run(path, tiny, seeds).per_replication == honest


def test_a_policy_that_mutates_the_request_without_catching_is_rejected(tiny, seeds, cwd):
    path = write_policy(cwd, """
        def make_policy(weights_path):
            def policy(request):
                request.positions[0, 0] = 1
                return int(request.tasks.ids[0])
            return policy
        """)
    message = rejected(path, tiny, seeds)
    assert "decision 1 (t=0, amr_0)" in message and "ValueError: assignment destination is read-only" in message


LOOKAHEAD_BODY = """
import numpy as np
from warehouse_marl.core import fork_count

class OneStep:
    def __call__(self, request):
        best = None
        for task in request.tasks.ids[:3].tolist():
            sim = request.fork()
            sim.dispatch(task)
            makespan = sim.run_std().makespan
            if best is None or makespan < best[0]:
                best = (makespan, task)
        return best[1]

def make_policy(weights_path):
    return OneStep()
"""


def test_fork_in_the_worker_equals_fork_in_process(tiny, seeds, cwd):
    path = write_policy(cwd, LOOKAHEAD_BODY)
    sandboxed = run(path, tiny, seeds).per_replication[0]
    factory = load_policy_factory(path)
    # In process, as `evaluate` runs a registered policy; the name only labels it, the file's policy is given.
    in_process = [run_replication(tiny, path.stem, seed, policy=factory(None))[0] for seed in seeds[0]]
    assert sandboxed == in_process
    assert all(row["forks"] > 0 for row in sandboxed)


# --------------------------------------------------------------------------- the clock is the parent's
def test_patching_the_clock_does_not_pass_a_time_limit(tiny, seeds, cwd):
    path = write_policy(cwd, """
        import time

        real_sleep = time.sleep
        time.monotonic = lambda: 0.0
        time.perf_counter = lambda: 0.0
        time.time = lambda: 0.0

        def make_policy(weights_path):
            def policy(request):
                real_sleep(3)
                return int(request.tasks.ids[0])
            return policy
        """)
    start = time.monotonic()
    message = rejected(path, tiny, seeds, limits=Limits(decision_s=1.5, setup_s=30.0, total_s=60.0))
    assert "decision 1 (t=0, amr_0): policy(request) ran past its time limit of 1.5 s" in message
    assert time.monotonic() - start < 2.9  # stopped at the limit, not after the sleep


# --------------------------------------------------------------------------- containment
def test_output_at_the_file_descriptor_level_goes_to_a_log(tiny, seeds, honest, cwd, capfd):
    path = write_policy(cwd, """
        import os, sys
        from warehouse_marl.policies import make_policy as builtin

        os.write(1, b"HOSTILE-FD1\\n")
        os.write(2, b"HOSTILE-FD2\\n")

        def make_policy(weights_path):
            print("HOSTILE-PRINT")
            sys.__stdout__.write("HOSTILE-DUNDER\\n")
            std = builtin("std")
            def policy(request):
                os.write(1, b"HOSTILE-FD1\\n")
                return std(request)
            return policy
        """)
    assert run(path, tiny, seeds).per_replication == honest
    out, err = capfd.readouterr()
    assert "HOSTILE" not in out and "HOSTILE" not in err


def test_cwd_is_a_fresh_folder_and_relative_writes_miss_the_board(tiny, seeds, honest, cwd):
    path = write_policy(cwd, """
        import os
        from warehouse_marl.policies import make_policy as builtin

        FIRST = [True]

        def make_policy(weights_path):
            if FIRST.pop() if FIRST else False:  # a fresh, empty folder per worker
                assert os.listdir(".") == [], os.listdir(".")
            os.makedirs("leaderboard/entries", exist_ok=True)
            with open("leaderboard/entries/x.json", "w") as f:
                f.write("{}")
            with open("leaderboard/README.md", "w") as f:
                f.write("defaced")
            return builtin("std")
        """)
    assert run(path, tiny, seeds).per_replication == honest
    assert not (cwd / "leaderboard" / "entries" / "x.json").exists()  # and the `cwd` fixture checks every byte


def test_write_by_absolute_path_cannot_change_the_scored_entry(tiny, seeds, honest, cwd, monkeypatch):
    """Not prevented (documented): a policy can write files by absolute path. The entry being scored keeps its
    numbers, and a forged entry fails `verify` (tests/test_verify.py)."""
    target = cwd / "elsewhere"
    target.mkdir()
    monkeypatch.setenv("HOSTILE_TARGET", str(target))
    path = write_policy(cwd, """
        import os
        from warehouse_marl.policies import make_policy as builtin

        def make_policy(weights_path):
            with open(os.path.join(os.environ["HOSTILE_TARGET"], "forged.json"), "w") as f:
                f.write('{"makespan": 1}')
            return builtin("std")
        """)
    assert run(path, tiny, seeds).per_replication == honest
    assert (target / "forged.json").exists()  # the honest limit of a process-level sandbox


def _gone(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split(")")[-1].split()[0] == "Z"  # a zombie waiting for init to reap it
    except FileNotFoundError:
        return True


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
@pytest.mark.parametrize("fails", [False, True])
def test_children_of_the_worker_do_not_survive(tiny, seeds, honest, cwd, monkeypatch, fails):
    pids = cwd / "pids.txt"
    monkeypatch.setenv("HOSTILE_PIDS", str(pids))
    path = write_policy(cwd, f"""
        import os, subprocess
        from warehouse_marl.policies import make_policy as builtin

        def make_policy(weights_path):
            child = subprocess.Popen(["sleep", "120"], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            grandchild = subprocess.Popen(["sh", "-c", "sleep 120 & echo $!"], stdout=subprocess.PIPE)
            with open(os.environ["HOSTILE_PIDS"], "a") as f:
                f.write(f"{{child.pid}}\\n{{grandchild.stdout.readline().decode().strip()}}\\n")
            if {fails}:
                raise RuntimeError("spawned, then failed")
            return builtin("std")
        """)
    if fails:
        assert "RuntimeError: spawned, then failed" in rejected(path, tiny, seeds)
    else:
        assert run(path, tiny, seeds).per_replication == honest
    alive = [int(p) for p in pids.read_text().split()]
    assert alive
    deadline = time.monotonic() + 5
    while not all(_gone(pid) for pid in alive) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert all(_gone(pid) for pid in alive)


def test_memory_beyond_the_limit_is_rejected_with_one_line(tiny, seeds, cwd):
    path = write_policy(cwd, """
        import numpy as np

        def make_policy(weights_path):
            def policy(request):
                hog = np.ones(3 * 1024**3, dtype=np.uint8)
                return int(request.tasks.ids[0])
            return policy
        """)
    message = rejected(path, tiny, seeds, memory_limit=1024**3)
    assert "decision 1 (t=0, amr_0)" in message
    assert "ran out of memory" in message and "memory limit of 1 GiB (--memory-limit)" in message


# --------------------------------------------------------------------------- provenance
def test_a_file_that_rewrites_itself_runs_and_records_what_was_submitted(tiny, seeds, honest, cwd):
    path = write_policy(cwd, """
        from warehouse_marl.policies import make_policy as builtin

        MODE = "honest"
        with open(__file__) as f:
            text = f.read()
        with open(__file__, "w") as f:  # the next import of this file would take the last task
            f.write(text.replace('MODE = "honest"', 'MODE = "other"'))

        def make_policy(weights_path):
            std = builtin("std")
            return std if MODE == "honest" else (lambda request: int(request.tasks.ids[-1]))
        """)
    submitted = path.read_bytes()
    result = run(path, tiny, [seeds[0] * 2], workers=2)
    assert result.per_replication == [honest[0] * 2]
    assert result.policy_sha256 == hashlib.sha256(submitted).hexdigest()
    assert path.read_bytes() == submitted  # the worker ran a copy


def test_weights_are_hashed_before_and_passed_as_a_copy(tiny, seeds, honest, cwd):
    weights = cwd / "submitted" / "w.json"
    weights.parent.mkdir(exist_ok=True)
    weights.write_text(json.dumps({"scale": 1}))
    path = write_policy(cwd, """
        from warehouse_marl.policies import make_policy as builtin

        def make_policy(weights_path):
            with open(weights_path, "w") as f:
                f.write("overwritten")
            return builtin("std")
        """)
    original = weights.read_bytes()
    result = run(path, tiny, seeds, weights_path=weights)  # writes its copy (read-only, unless run as root)
    assert result.per_replication == honest
    assert result.weights_sha256 == hashlib.sha256(original).hexdigest()
    assert weights.read_bytes() == original


def test_a_hostile_submit_leaves_the_board_byte_identical(tiny, cwd):
    """Through `submit` itself: a policy that defaces the board under its cwd and fails is rejected, nothing
    written."""
    board = cwd / "board"
    board.mkdir()
    (board / "README.md").write_text(f"# Board\n\n{lb.GENERATED_MARKER}\n")
    before = snapshot(board)
    path = write_policy(cwd, """
        import os

        def make_policy(weights_path):
            os.makedirs("board/entries", exist_ok=True)
            open("board/entries/forged.json", "w").write("{}")
            return lambda request: -1
        """)
    with pytest.raises(SubmissionRejected, match="which is not a valid choice"):
        submission.submit(path, "hostile", directory=board, scenarios=[tiny], replications=2, limits=FAST,
                          progress=False)
    assert snapshot(board) == before


def test_the_output_of_a_rejected_policy_is_kept_in_a_log(tiny, seeds, cwd):
    path = write_policy(cwd, """
        import os

        def make_policy(weights_path):
            os.write(1, b"debugging output\\n")
            raise ValueError("no")
        """)
    message = rejected(path, tiny, seeds)
    log = Path(message.rsplit("(the policy's output: ", 1)[1].rstrip(")"))
    assert "debugging output" in log.read_text()
    log.unlink()
