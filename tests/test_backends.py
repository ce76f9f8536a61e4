"""The Ray backend: the process backend's numbers seed by seed, failures named, retries, the address, the bar.

The tests that run on Ray share one local instance with 2 CPUs (``local_ray``, module scope: a start costs
seconds) and skip with the install line where Ray is not installed. The others (a missing Ray, ``--address``
reaching ``ray.init``, the CLI's flags, the reusable harness) run without it, on a stand-in ``ray`` module.
"""

from __future__ import annotations

import json
import os
import re
import textwrap
from pathlib import Path

import numpy as np
import pytest

from warehouse_marl.cli import main
from warehouse_marl.core.scenarios import get_scenario
from warehouse_marl.evaluation import (
    Limits,
    PolicyHarness,
    SubmissionRejected,
    backends,
    evaluate,
    run_policy_file,
    run_replication,
    seeds_for,
    submission,
)
from warehouse_marl.evaluation.bounds import compute_bounds
from warehouse_marl.policies import registry as policy_registry
from warehouse_marl.policies.rules import ShortestTravelDistance

ROOT = Path(__file__).resolve().parents[1]
RANDOM_FILE = ROOT / "leaderboard" / "baselines" / "random.py"
STD_FILE = ROOT / "leaderboard" / "baselines" / "std.py"
FAST = Limits(decision_s=5.0, setup_s=30.0, total_s=120.0)
TINY_NAME = "raytiny"  # the conftest fixtures' scenario here: raytinyA2-v0


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def local_ray():
    """One local Ray instance with 2 CPUs for the module (the backend uses it as it is and leaves it running)."""
    ray = pytest.importorskip("ray", reason=f"Ray is not installed; the ray backend's tests need it: "
                                            f"{backends.RAY_INSTALL}")
    if ray.is_initialized():  # pragma: no cover - another module's instance
        yield ray
        return
    path = os.pathsep.join(p for p in (str(ROOT), os.environ.get("PYTHONPATH", "")) if p)
    ray.init(address="local", num_cpus=2, include_dashboard=False, logging_level="WARNING",  # never a running cluster
             runtime_env={"env_vars": {"PYTHONPATH": path}})  # the workers import this module's policies
    yield ray
    ray.shutdown()


def register(monkeypatch, name: str, factory, **kwargs) -> None:
    """Register a policy for this test only (the Ray tasks receive it from the driver's registry)."""
    monkeypatch.setitem(policy_registry._REGISTRY, name, (factory, kwargs))


def first_draw(scenario, seed: int) -> int:
    """The first draw of the replication's policy stream, as a policy's ``reset(rng)`` sees it."""
    return int(np.random.default_rng(scenario.simulation(seed).policy_seed).integers(2**62))


class FailsOnOneSeed(ShortestTravelDistance):
    """STD, except that it raises on the replication whose policy stream starts with ``target``."""

    def __init__(self, target: int) -> None:
        self.target, self.fail = target, False

    def reset(self, rng) -> None:
        self.fail = int(rng.integers(2**62)) == self.target

    def __call__(self, request):
        if self.fail:
            return 1 // 0
        return super().__call__(request)


class CrashesOnce(ShortestTravelDistance):
    """STD, except that the first call anywhere (no ``marker`` file yet) ends its process, as a dying node does."""

    def __init__(self, marker: str) -> None:
        self.marker = marker

    def __call__(self, request):
        try:
            fd = os.open(self.marker, os.O_CREAT | os.O_EXCL | os.O_WRONLY)
        except FileExistsError:
            return super().__call__(request)
        os.close(fd)
        os._exit(3)


def policy_file(folder: Path, body: str, name: str = "my_policy.py") -> Path:
    path = folder / name
    path.write_text(textwrap.dedent(body))
    return path


# --------------------------------------------------------------------------- the same numbers
def test_evaluate_on_ray_equals_the_process_backend_seed_by_seed(local_ray, tiny):
    process = evaluate([tiny, "S1A2"], ["std", "random"], 4, "dev", workers=1, progress=False)
    ray = evaluate([tiny, "S1A2"], ["std", "random"], 4, "dev", progress=False, backend="ray")
    assert ray == process  # every mean, std and per-replication row
    s1a2 = get_scenario("S1A2")
    for result, scenario in zip(ray, (tiny, s1a2)):
        reps = result["policies"]["random"]["per_replication"]
        seeds = list(seeds_for(scenario.id, "dev", 4))
        assert [r["seed"] for r in reps] == seeds
        # random draws from each replication's own stream: the rows are run_replication's, seed by seed
        assert reps == [run_replication(scenario, "random", s)[0] for s in seeds]
    assert ray[1]["policies"]["random"]["per_replication"] != ray[1]["policies"]["std"]["per_replication"]


def test_submission_on_ray_equals_the_process_backend(local_ray, tiny, tmp_path):
    seeds = [list(seeds_for(tiny.id, "official", 5))]
    process = run_policy_file(RANDOM_FILE, [tiny], seeds, limits=FAST, progress=False)
    ray = backends.run_policy_file_on_ray(backends.RayBackend(), RANDOM_FILE, [tiny], seeds, limits=FAST,
                                          progress=False)
    assert ray.per_replication == process.per_replication
    assert ray.truncated == process.truncated
    assert (ray.policy_sha256, ray.weights_sha256) == (process.policy_sha256, process.weights_sha256)
    assert ray.workers == 2  # a policy host per CPU of the instance


def test_submit_on_ray_writes_the_entry_the_process_backend_writes(local_ray, tiny, tmp_path, monkeypatch):
    monkeypatch.setattr(submission.lb, "render_chart", lambda entries: b"\x89PNG stand-in")
    kwargs = {"scenarios": [tiny], "replications": 4, "limits": FAST, "progress": False}
    a = submission.submit(RANDOM_FILE, "random", directory=tmp_path / "a", **kwargs).entry
    b = submission.submit(RANDOM_FILE, "random", directory=tmp_path / "b", backend="ray", **kwargs).entry
    for entry in (a, b):
        for key in ("date", "wall_time_s", "workers"):
            entry.pop(key)
    computes = [[block.pop("compute") for block in entry["scenarios"].values()] for entry in (a, b)]
    assert [[c["decisions"] for c in cs] for cs in computes[0:1]] == [[c["decisions"] for c in cs] for cs in computes[1:]]
    assert a == b  # every number but the timings of each decision


def test_bounds_on_ray_equal_the_process_backend(local_ray, tiny):
    seeds = list(seeds_for(tiny.id, "dev", 3))
    def strip(rows):  # the solver's seconds are a timing
        return [{k: v for k, v in r.items() if k != "seconds"} for r in rows]

    # A generous wall-clock limit: under load a 5 s limit cut a solve short on one backend (not optimal there).
    assert strip(compute_bounds(tiny, seeds, 120.0, progress=False, backend="ray")) == strip(
        compute_bounds(tiny, seeds, 120.0, progress=False))


def test_cli_evaluate_json_on_ray_equals_workers_1(local_ray, tiny, capsys):
    args = ["evaluate", "--scenario", tiny.id, "--policy", "std,random", "--replications", "3", "--json",
            "--no-progress"]
    assert main(args) == 0
    process = json.loads(capsys.readouterr().out)
    assert main(args + ["--backend", "ray"]) == 0
    assert json.loads(capsys.readouterr().out) == process


# --------------------------------------------------------------------------- failures
def test_a_failing_policy_is_reported_with_its_scenario_policy_and_seed(local_ray, tiny, monkeypatch):
    seeds = list(seeds_for(tiny.id, "official", 4))
    target = seeds[2]
    register(monkeypatch, "fails-once", FailsOnOneSeed, target=first_draw(tiny, target))
    with pytest.raises(backends.ReplicationFailed) as caught:
        evaluate([tiny], ["std", "fails-once"], 4, progress=False, backend="ray")
    failed = caught.value
    assert (failed.scenario, failed.policy, failed.seed) == (tiny.id, "fails-once", target)
    assert re.match(rf"scenario {tiny.id}, policy fails-once, seed {target}: ZeroDivisionError: .* "
                    r"\(at test_backends\.py:\d+, in __call__\)", str(failed)), str(failed)


def test_cli_reports_a_failing_replication_in_one_line(local_ray, tiny, monkeypatch, capsys):
    target = seeds_for(tiny.id, "official", 3)[1]
    register(monkeypatch, "fails-once", FailsOnOneSeed, target=first_draw(tiny, target))
    code = main(["evaluate", "--scenario", tiny.id, "--policy", "std,fails-once", "--replications", "3",
                 "--backend", "ray", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1
    assert f"warehouse-marl evaluate: error: scenario {tiny.id}, policy fails-once, seed {target}: " \
           "ZeroDivisionError" in err


def test_a_dead_worker_is_retried_and_the_results_stand(local_ray, tiny, monkeypatch, tmp_path):
    register(monkeypatch, "crashes-once", CrashesOnce, marker=str(tmp_path / "crashed"))
    results = evaluate([tiny], ["crashes-once"], 3, progress=False, backend=backends.RayBackend(max_retries=1))
    assert (tmp_path / "crashed").exists()  # a worker did die
    std = evaluate([tiny], ["std"], 3, progress=False)
    assert results[0]["policies"]["crashes-once"]["per_replication"] == std[0]["policies"]["std"]["per_replication"]


def test_a_dead_worker_without_retries_is_reported_with_its_seed(local_ray, tiny, monkeypatch, tmp_path):
    register(monkeypatch, "crashes-once", CrashesOnce, marker=str(tmp_path / "crashed"))
    with pytest.raises(backends.ReplicationFailed) as caught:
        evaluate([tiny], ["crashes-once"], 3, progress=False, backend=backends.RayBackend(max_retries=0))
    failed = caught.value
    assert failed.policy == "crashes-once" and failed.seed in seeds_for(tiny.id, "official", 3)
    assert "died" in failed.reason and "tried 1 time" in failed.reason


def test_a_rejected_submission_on_ray_names_file_scenario_and_seed(local_ray, tiny, tmp_path):
    path = policy_file(tmp_path, """
        def make_policy(weights_path=None):
            return lambda request: 1 // 0
    """)
    with pytest.raises(SubmissionRejected, match=rf"my_policy\.py: scenario {tiny.id}, seed \d+, decision 1 "
                                                 r"\(t=0, amr_0\): the policy raised ZeroDivisionError"):
        backends.run_policy_file_on_ray(backends.RayBackend(), path, [tiny], [[1, 2, 3]], limits=FAST,
                                        progress=False)


def test_the_decision_limit_holds_on_ray(local_ray, tiny, tmp_path):
    path = policy_file(tmp_path, """
        import time

        def make_policy(weights_path=None):
            def policy(request):
                time.sleep(30)
            return policy
    """)
    with pytest.raises(SubmissionRejected, match=r"policy\(request\) ran past its time limit of 0\.5 s"):
        backends.run_policy_file_on_ray(backends.RayBackend(), path, [tiny], [[1]],
                                        limits=Limits(decision_s=0.5, setup_s=30.0, total_s=60.0), progress=False)


def test_a_node_with_another_version_is_refused(local_ray, tiny, monkeypatch):
    monkeypatch.setattr(backends, "__version__", "0.0.0-other")  # what the driver sends
    with pytest.raises(backends.BackendError, match=r"runs warehouse_marl .* the driver 0\.0\.0-other; install "
                                                    "the same version on every node"):
        evaluate([tiny], ["std"], 1, progress=False, backend="ray")


# --------------------------------------------------------------------------- the progress bar
def test_progress_bar_counts_every_task(local_ray, tiny, capsys):
    evaluate([tiny], ["std", "random"], 3, progress=True, backend="ray")
    err = capsys.readouterr().err
    assert re.search(r"replications: 100%\|.*\| 6/6 ", err), err
    backends.run_policy_file_on_ray(backends.RayBackend(), STD_FILE, [tiny], [[1, 2]], limits=FAST,
                                    progress=True, label="scoring std")
    assert re.search(r"scoring std: 100%\|.*\| 2/2 ", capsys.readouterr().err)


# --------------------------------------------------------------------------- without Ray: a stand-in module
class FakeRay:
    """Records ``ray.init``'s arguments; ``fail`` makes it raise as an unreachable cluster does."""

    def __init__(self, fail: bool = False) -> None:
        self.fail, self.calls, self.shut = fail, [], False

    def is_initialized(self) -> bool:
        return False

    def init(self, address=None, **kwargs):
        self.calls.append((address, kwargs))
        if self.fail:
            raise ConnectionError(f"could not reach {address}")

    def shutdown(self) -> None:
        self.shut = True


@pytest.mark.parametrize("address, client", [("10.0.0.5:6379", False), ("ray://10.0.0.5:10001", True),
                                             (None, False)])
def test_the_address_reaches_ray_init(monkeypatch, address, client):
    fake = FakeRay()
    monkeypatch.setattr(backends, "import_ray", lambda: fake)
    monkeypatch.delenv("RAY_ADDRESS", raising=False)
    with backends.ray_session(backends.RayBackend(address)) as ray:
        assert ray is fake
    assert fake.calls == [(address, {} if client else {"include_dashboard": False, "logging_level": 30})]
    assert fake.shut


def test_cli_passes_the_address_and_reports_an_unreachable_cluster(monkeypatch, capsys, tiny):
    fake = FakeRay(fail=True)
    monkeypatch.setattr(backends, "import_ray", lambda: fake)
    code = main(["evaluate", "--scenario", tiny.id, "--replications", "2", "--backend", "ray",
                 "--address", "ray://head.example:10001"])
    err = capsys.readouterr().err
    assert code == 1
    assert fake.calls[0][0] == "ray://head.example:10001"
    assert "error: Ray could not start or join the cluster at address 'ray://head.example:10001': " \
           "ConnectionError: could not reach ray://head.example:10001" in err


def test_submit_passes_the_address(monkeypatch, capsys, tmp_path):
    fake = FakeRay(fail=True)
    monkeypatch.setattr(backends, "import_ray", lambda: fake)
    code = main(["submit", str(STD_FILE), "--name", "x", "--backend", "ray", "--address", "10.1.2.3:6379",
                 "--max-retries", "5", "--leaderboard-dir", str(tmp_path / "board"), "--no-progress"])
    assert code == 1
    assert fake.calls[0][0] == "10.1.2.3:6379"
    assert "nothing was written" in capsys.readouterr().err
    assert not (tmp_path / "board" / "entries" / "x.json").exists()


def test_a_missing_ray_names_the_install_line(monkeypatch, capsys, tiny):
    monkeypatch.setitem(__import__("sys").modules, "ray", None)  # `import ray` raises ImportError
    with pytest.raises(backends.BackendError, match=re.escape(backends.RAY_INSTALL)):
        backends.import_ray()
    code = main(["evaluate", "--scenario", tiny.id, "--replications", "1", "--backend", "ray"])
    assert code == 1
    assert backends.RAY_INSTALL in capsys.readouterr().err


@pytest.mark.parametrize("argv, mentions", [
    (["evaluate", "--address", "h:6379"], "--address needs --backend ray"),
    (["evaluate", "--max-retries", "2"], "--max-retries needs --backend ray"),
    (["evaluate", "--backend", "ray", "--workers", "2"], "--workers 2 is for --backend process"),
    (["evaluate", "--backend", "ray", "--max-retries", "-1"], "must be an integer >= 0"),
    (["evaluate", "--backend", "dask"], "invalid choice: 'dask'"),
    (["submit", "x.py", "--check", "--address", "h:6379"], "--address needs --backend ray"),
    (["leaderboard", "--check-sample", "1", "--backend", "ray", "--workers", "2"], "--workers 2 is for"),
    (["bounds", "--address", "h:6379"], "--address needs --backend ray"),
    (["verify", "e.json", "--policy", "p.py", "--max-retries", "1"], "--max-retries needs --backend ray"),
])
def test_cli_backend_flags_are_checked(capsys, argv, mentions):
    assert main(argv) == 2
    assert mentions in capsys.readouterr().err


def test_backend_arguments_are_checked():
    with pytest.raises(ValueError, match="unknown backend 'dask'"):
        backends.resolve_backend("dask")
    with pytest.raises(ValueError, match="max_retries must be an integer >= 0"):
        backends.RayBackend(max_retries=-1)
    with pytest.raises(ValueError, match="address must be a non-empty string"):
        backends.RayBackend(address=" ")
    assert backends.resolve_backend("process") is None and backends.resolve_backend(None) is None
    assert backends.resolve_backend("ray") == backends.RayBackend()
    from warehouse_marl.cli import _common

    assert _common._DEFAULT_MAX_RETRIES == backends.DEFAULT_MAX_RETRIES  # --help states the real default


# --------------------------------------------------------------------------- the harness a policy host holds
def test_a_harness_serves_several_runs_with_run_policy_files_numbers(tiny):
    seeds = list(seeds_for(tiny.id, "official", 4))
    expected = run_policy_file(RANDOM_FILE, [tiny], [seeds], limits=FAST, progress=False)
    with PolicyHarness(RANDOM_FILE.name, RANDOM_FILE.read_bytes(), None, None, [tiny], 1, FAST) as harness:
        first, first_flags = harness.run([(0, s) for s in seeds[:1]])
        rest, flags = harness.run([(0, s) for s in seeds[1:]])
        assert harness.alive
        scratch = harness._scratch
        assert harness.policy_sha256 == expected.policy_sha256
    assert first + rest == expected.per_replication[0]
    assert sum(first_flags + flags) == expected.truncated[0]
    assert not scratch.exists()  # closed: the workers stopped, the scratch folder removed
    with pytest.raises(RuntimeError, match="closed"):
        harness.run([(0, seeds[0])])


def test_train_marl_shards_on_ray_equal_this_process(local_ray, tmp_path):
    pytest.importorskip("sb3_contrib")
    from warehouse_marl.rl.marl import train_marl
    from warehouse_marl.rl.marl_config import MarlConfig

    config = MarlConfig(algo="mappo", scenarios=("S2A4-v0",), decisions=200, num_envs=4, shards=2, n_steps=200,
                        batch_size=100, n_epochs=1, eval_every=200, eval_seeds=2, stats_decisions=50, hidden=8)
    pool = backends.RayPool(backends.RayBackend(), "train-marl shards")
    here = train_marl(config, tmp_path / "here", seed=0, progress=False)
    there = train_marl(config, tmp_path / "ray", seed=0, progress=False, mapper=pool.map)
    points = [[{k: v for k, v in row.items() if k != "wall_s"} for row in run["curve"]] for run in (here, there)]
    assert points[0] == points[1] and len(points[0]) == 2
