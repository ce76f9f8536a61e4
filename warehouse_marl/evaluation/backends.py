"""Where the replications of ``evaluate`` and ``submit`` run: this machine's process pool, or a Ray cluster.

``--backend process`` (the default) is :func:`warehouse_marl.evaluation.evaluate`'s pool of ``--workers``
processes on one machine. ``--backend ray`` runs the same replications on `Ray <https://docs.ray.io>`_, a
local instance or a cluster (``--address``), with **one Ray task per (scenario, policy, seed)**: Ray places the
tasks on the cluster's CPUs, re-runs a task whose worker process or node died (``max_retries``), and the driver
shows a progress bar as tasks finish. A replication is a pure function of (scenario, policy, seed), so the
results are those of ``--workers 1``, seed by seed, on any cluster. Ray is imported only here and only when the
ray backend is used (``pip install "warehouse-marl[ray]"``).

**Trusted code** (``evaluate``'s registered policies, STD's runs in ``submit``) runs as plain Ray tasks:
:func:`run_tasks` calls a module-level function of the package (by reference, so every node runs its own
installed copy) after checking that the node's ``warehouse_marl`` version is the driver's. A policy registered at
run time is sent with each task (:func:`warehouse_marl.policies.registry.policy_entry`), so it is known on
every node, which a spawned process-pool worker does not see.

**A submission's policy file** runs under the same harness as on one machine
(:class:`~warehouse_marl.evaluation.harness.PolicyHarness`, :func:`run_policy_file_on_ray`), so its integrity
guarantees hold node by node:

- The driver reads the policy file and the weights once and hashes them; the bytes travel through Ray's object
  store, and every Ray actor (a *policy host*, one per CPU used) hands them to a ``PolicyHarness`` that writes its
  own read-only copy, hashes it again and runs it in one contained worker process: its own session and process
  group, the address-space limit, its output to a log file, a fresh empty working directory, SIGINT ignored.
  Every task returns the sha256 of the bytes its harness ran, and the driver checks it against its own.
- Each replication is one actor task. The simulation, the measures and the clock are in the policy host (the
  trusted side of the harness, as the parent is on one machine); the policy's worker only answers dispatch
  requests, and only plain data comes back from it (the unpickler accepts no class). Nothing the policy does in
  its process changes a measure or a time limit. The per-call limits (``decision_s``, ``setup_s``) are enforced
  by the host's clock, as on one machine; the driver enforces ``total_s`` over the whole run and cancels the
  rest when it passes.
- A host keeps its worker between replications (its start, a fresh interpreter with the maps and route tables
  and the file's import, is paid once per host, as the process pool pays it once per worker); every replication
  still gets a fresh policy from ``make_policy`` and a generator from its own policy stream. A rejection stops
  every host's worker; the driver closes every host at the end (workers stopped, scratch folders removed).

What it is not, on a cluster as on one machine: a security sandbox. The policy runs with the permissions of the
user who started the Ray node.
"""

from __future__ import annotations

import contextlib
import logging
import os
import re
import socket
import sys
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path

from warehouse_marl._version import __version__
from warehouse_marl.core.scenarios import Scenario
from warehouse_marl.evaluation.harness import PolicyHarness, SandboxResult, scenario_compute
from warehouse_marl.evaluation.limits import Limits
from warehouse_marl.evaluation.policy_file import check_policy_path, read_policy_files
from warehouse_marl.evaluation.rejection import SubmissionRejected
from warehouse_marl.evaluation.worker import DEFAULT_MEMORY_LIMIT

BACKENDS = ("process", "ray")
"""The backends: ``"process"`` (a process pool on this machine, the default) and ``"ray"``."""

RAY_INSTALL = 'pip install "warehouse-marl[ray]"'
"""The install line for the ray backend's dependency (Ray itself)."""

DEFAULT_MAX_RETRIES = 3
"""Times Ray re-runs a task whose worker process or node died, by default (a policy's own exception: never)."""


class BackendError(RuntimeError):
    """The Ray backend cannot run: Ray is not installed, the cluster cannot be reached, or a node runs another
    version of ``warehouse_marl``."""


class ReplicationFailed(RuntimeError):
    """A replication failed on the Ray backend, after its retries; the message names its scenario, policy and seed.

    Attributes:
        scenario: The scenario id.
        policy: The policy name.
        seed: The replication seed.
        reason: What failed, one line (the exception, where it was raised, the node).
    """

    def __init__(self, scenario: str, policy: str, seed: int, reason: str) -> None:
        super().__init__(f"scenario {scenario}, policy {policy}, seed {seed}: {reason}")
        self.scenario, self.policy, self.seed, self.reason = scenario, policy, int(seed), reason


@dataclass(frozen=True)
class RayBackend:
    """Run on Ray: the cluster to use and how often to retry a task whose worker died.

    Attributes:
        address: The cluster, as ``ray.init`` takes it: ``None`` lets Ray choose (the cluster in ``RAY_ADDRESS``
            or one started on this machine with ``ray start``, else a new local instance on this machine's CPUs);
            ``"auto"`` (a cluster this machine is a node of, never a new one); ``"HOST:6379"`` (the head's GCS
            port, from a machine in the cluster); ``"ray://HOST:10001"`` (Ray Client, from outside it);
            ``"local"`` (always a new local instance).
        max_retries: Times Ray re-runs a task whose worker process or node died (``max_retries`` of a task,
            ``max_restarts`` and ``max_task_retries`` of a policy host); an exception of the code itself is
            reported at once, never retried.
    """

    address: str | None = None
    max_retries: int = DEFAULT_MAX_RETRIES

    def __post_init__(self) -> None:
        if self.address is not None and (not isinstance(self.address, str) or not self.address.strip()):
            raise ValueError(f"RayBackend.address must be a non-empty string or None, got {self.address!r}")
        if not isinstance(self.max_retries, int) or isinstance(self.max_retries, bool) or self.max_retries < 0:
            raise ValueError(f"RayBackend.max_retries must be an integer >= 0, got {self.max_retries!r}")


def resolve_backend(backend: str | RayBackend | None) -> RayBackend | None:
    """The Ray backend to use, or ``None`` for the process pool.

    Args:
        backend: ``"process"`` or ``None`` (the pool), ``"ray"`` (:class:`RayBackend` with its defaults) or a
            :class:`RayBackend`.

    Raises:
        ValueError: Any other value (the message lists the backends).
    """
    if backend is None or backend == "process":
        return None
    if backend == "ray":
        return RayBackend()
    if isinstance(backend, RayBackend):
        return backend
    raise ValueError(f"unknown backend {backend!r}; valid: {', '.join(BACKENDS)} (or a RayBackend)")


def import_ray():
    """The ``ray`` module.

    Raises:
        BackendError: Ray is not installed; the message gives the install line.
    """
    try:
        import ray
    except ImportError as exc:
        raise BackendError(f"the ray backend needs Ray, which is not installed ({exc}); install it with: "
                           f"{RAY_INSTALL}") from None
    return ray


@contextlib.contextmanager
def ray_session(backend: RayBackend) -> Iterator:
    """Ray, connected for the block: ``with ray_session(RayBackend()) as ray: ...``.

    If Ray is already initialized in this process (by the caller, or an outer ``ray_session``), it is used as it
    is and left running. Otherwise ``ray.init(address=backend.address)`` starts or joins the cluster, and
    ``ray.shutdown()`` disconnects at the end (stopping a local instance it started).

    Raises:
        BackendError: Ray is not installed, or the cluster cannot be reached (the message names the address).
    """
    ray = import_ray()
    if ray.is_initialized():
        yield ray
        return
    address = backend.address
    client = (address or os.environ.get("RAY_ADDRESS", "")).startswith("ray://")
    options = {} if client else {"include_dashboard": False, "logging_level": logging.WARNING}
    try:
        ray.init(address=address, **options)
    except (ConnectionError, TimeoutError, OSError, RuntimeError, ValueError) as exc:
        where = "a local instance (no address)" if address is None else f"address {address!r}"
        raise BackendError(f"Ray could not start or join the cluster at {where}: {type(exc).__name__}: "
                           f"{_first_line(exc)}") from exc
    try:
        yield ray
    finally:
        ray.shutdown()


def cluster_cpus(ray) -> int:
    """The CPUs of the connected cluster (at least 1)."""
    return max(1, int(ray.cluster_resources().get("CPU", 1)))


# --------------------------------------------------------------------------- on a node
def _check_node(version: str) -> None:
    """Raise :class:`BackendError` on a node whose ``warehouse_marl`` is not the driver's ``version``."""
    if version != __version__:
        raise BackendError(
            f"the Ray node {socket.gethostname()} runs warehouse_marl {__version__} ({Path(__file__).parent.parent}), "
            f"the driver {version}; install the same version on every node"
        )


def _call(version: str, fn: Callable, *args):
    """The body of every plain Ray task: check the node, then ``fn(*args)`` (``fn`` travels by reference)."""
    _check_node(version)
    return fn(*args)


class _PolicyHost:
    """A Ray actor holding one :class:`~warehouse_marl.evaluation.harness.PolicyHarness` (made at its first task).

    Args:
        version: The driver's ``warehouse_marl`` version (checked here).
        scenarios: The run's scenarios (jobs name them by index).
        limits: The per-call limits the harness enforces (its ``total_s`` too; the driver's clock counts first).
        memory_limit: The policy worker's address-space limit.
    """

    def __init__(self, version: str, scenarios: list[Scenario], limits: Limits, memory_limit: int | None) -> None:
        self._version, self._scenarios = version, scenarios
        self._limits, self._memory_limit = limits, memory_limit
        self._harness: PolicyHarness | None = None

    def run(self, job_id: int, k: int, seed: int, files: list) -> tuple:
        """One replication: ``(job_id, row, truncated, policy sha256, weights sha256, (cpu ms, wall ms))``.

        The last item is the harness's per-decision times of the replication
        (:attr:`~warehouse_marl.evaluation.harness.PolicyHarness.times`), measured on this host.

        ``files`` is ``[ObjectRef]`` of ``(policy name, policy bytes, weights name, weights bytes)``, fetched only
        to make the harness (at the first task, and after a restart of this actor).

        Raises:
            SubmissionRejected: The policy failed (the harness is then stopped; later tasks fail the same way).
        """
        _check_node(self._version)
        if self._harness is None:
            import ray

            name, policy_bytes, weights_name, weights_bytes = ray.get(files[0])
            self._harness = PolicyHarness(name, policy_bytes, weights_name, weights_bytes, self._scenarios, 1,
                                          self._limits, self._memory_limit)
        if not self._harness.alive:
            raise SubmissionRejected(f"{self._harness.name}: this policy host stopped after an earlier rejection")
        rows, flags = self._harness.run([(k, seed)])
        return (job_id, rows[0], flags[0], self._harness.policy_sha256, self._harness.weights_sha256,
                self._harness.times[0])

    def close(self) -> bool:
        """Stop the harness's worker and remove its scratch folder."""
        if self._harness is not None:
            self._harness.close()
        return True


# --------------------------------------------------------------------------- on the driver
def _first_line(exc: BaseException) -> str:
    text = re.sub(r"\x1b\[[0-9;]*m", "", str(exc)).strip()  # Ray colours some of its messages
    return text.splitlines()[0] if text else type(exc).__name__


def _remote_where(text: str) -> str:
    """``" (at file.py:12, in f)"``: the innermost frame of a RayTaskError's remote traceback, else ``""``."""
    frames = re.findall(r'File "([^"]+)", line (\d+), in (\S+)', text)
    if not frames:
        return ""
    file, line, function = frames[-1]
    return f" (at {Path(file).name}:{line}, in {function})"


def failure_reason(ray, exc: BaseException, max_retries: int) -> tuple[str, BaseException | None]:
    """One line saying why a Ray task failed, and the task's own exception (``None`` for a system failure).

    Args:
        ray: The ``ray`` module.
        exc: What ``ray.get`` raised.
        max_retries: The retries the task had (named for a system failure, which Ray retried).
    """
    if isinstance(exc, ray.exceptions.RayTaskError):
        text = str(exc)  # "ray::f() (pid=.., ip=..)" and the remote traceback
        node = re.search(r"\bip=([^\s,)]+)", text)
        on_node = f" on node {node.group(1)}" if node else ""
        cause = getattr(exc, "cause", None)
        if cause is not None and not isinstance(cause, ray.exceptions.RayError):
            message = str(cause)
            what = f"{type(cause).__name__}: {message}" if message else type(cause).__name__
            return f"{_first_line_of(what)}{_remote_where(text)}{on_node}", cause
        return f"{_first_line(exc)}{on_node}", None
    tries = f"tried {max_retries + 1} time{'s' if max_retries else ''}"
    return f"{type(exc).__name__}: {_first_line(exc)} (its worker or node died; {tries})", None


def _first_line_of(text: str) -> str:
    text = text.strip()
    return text.splitlines()[0] if text else text


def _progress_bar(total: int, progress: bool, desc: str, unit: str):
    from tqdm import tqdm

    return tqdm(total=total, desc=desc, unit=unit, file=sys.stderr, disable=not progress, dynamic_ncols=True)


def _gather(ray, refs: list, bar, on_error: Callable[[int, BaseException], BaseException]) -> list:
    """The results of ``refs`` in their order, the bar updated as each finishes; the rest cancelled on an error."""
    index = {ref: i for i, ref in enumerate(refs)}
    results: list = [None] * len(refs)
    pending = list(refs)
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1, timeout=1.0)
            if ready and pending:  # harvest everything else that is ready, in one call
                more, pending = ray.wait(pending, num_returns=len(pending), timeout=0)
                ready += more
            for ref in ready:
                try:
                    results[index[ref]] = ray.get(ref)
                except ray.exceptions.RayError as exc:
                    raise on_error(index[ref], exc) from None
                bar.update(1)
    except BaseException:
        for ref in pending:
            with contextlib.suppress(Exception):  # already finished or not cancellable: it is dropped either way
                ray.cancel(ref)
        raise
    return results


def run_tasks(
    backend: RayBackend,
    fn: Callable,
    jobs: Sequence[tuple],
    labels: Sequence[tuple[str, str, int]],
    progress: bool = True,
    desc: str = "replications",
    unit: str = "rep",
) -> list:
    """``fn(*job)`` for every job, one Ray task each, results in the order of ``jobs``.

    Args:
        backend: The cluster and the retries.
        fn: A module-level function of the package (it travels by reference: every node runs its own copy).
        jobs: The argument tuples.
        labels: Per job, ``(scenario id, policy name, seed)``, to name a failed one.
        progress: Show a tqdm progress bar on stderr, updated as tasks finish.
        desc: The bar's description.
        unit: The bar's unit.

    Raises:
        ReplicationFailed: A task failed (the code raised, or its worker or node died ``max_retries + 1`` times);
            the other tasks are cancelled.
        BackendError: Ray is missing or unreachable, or a node runs another ``warehouse_marl`` version.
    """
    if len(labels) != len(jobs):
        raise ValueError(f"need one label per job, got {len(labels)} for {len(jobs)} jobs")
    with ray_session(backend) as ray:
        task = ray.remote(_call).options(max_retries=backend.max_retries, retry_exceptions=False, num_cpus=1)

        def on_error(i: int, exc: BaseException) -> BaseException:
            reason, cause = failure_reason(ray, exc, backend.max_retries)
            if isinstance(cause, BackendError):
                return cause
            return ReplicationFailed(*labels[i], reason)

        refs = [task.remote(__version__, fn, *job) for job in jobs]
        with _progress_bar(len(jobs), progress, desc, unit) as bar:
            return _gather(ray, refs, bar, on_error)


class RayPool:
    """A training command's workers as Ray tasks: ``map`` is ``WorkerPool.map``
    (:mod:`warehouse_marl.rl.distill_pool`) with one task per job; call it inside a :func:`ray_session` (the
    session, and Ray's worker processes, then serve every ``map`` of the run).

    Args:
        backend: The cluster and the retries.
        what: What the jobs are, to name a failed one (e.g. ``"train-marl shards"``).
    """

    def __init__(self, backend: RayBackend, what: str):
        self.backend, self.what = backend, what

    def map(self, fn: Callable, jobs: Sequence[tuple], progress=None) -> list:
        """``[fn(*job) for job in jobs]``, in order, one Ray task each; ``progress`` (a tqdm bar) counts them."""
        labels = [(self.what, fn.__name__, k) for k in range(len(jobs))]
        results = run_tasks(self.backend, fn, jobs, labels, progress=False)
        if progress is not None:
            progress.update(len(jobs))
        return results

    def close(self) -> None:
        """Nothing to stop: the session owns the workers."""


def _star(job: tuple):
    fn, args = job
    return fn(*args)


def map_jobs(fn: Callable, jobs: Sequence[tuple], labels: Sequence[tuple[str, str, int]], workers: int = 1,
             progress: bool = True, backend: str | RayBackend | None = None, desc: str = "jobs",
             unit: str = "job") -> list:
    """``fn(*job)`` for every job, results in the order of ``jobs``, with a progress bar on stderr: in this
    process (``workers`` 1), over ``workers`` processes, or one Ray task each (``backend`` ``"ray"`` or a
    :class:`RayBackend`; ``workers`` not used). ``fn`` is a module-level function of the package; ``labels``
    name a failed job on Ray, as for :func:`run_tasks`."""
    import concurrent.futures

    ray_backend = resolve_backend(backend)
    if ray_backend is not None:
        return run_tasks(ray_backend, fn, jobs, labels, progress, desc=desc, unit=unit)
    with _progress_bar(len(jobs), progress, desc, unit) as bar:
        if workers == 1:
            results = []
            for job in jobs:
                results.append(fn(*job))
                bar.update()
            return results
        with concurrent.futures.ProcessPoolExecutor(max_workers=min(workers, max(len(jobs), 1))) as pool:
            results = []
            for result in pool.map(_star, [(fn, job) for job in jobs]):
                results.append(result)
                bar.update()
            return results


def run_policy_file_on_ray(
    backend: RayBackend,
    policy_file: str | Path,
    scenarios: Sequence[Scenario],
    seeds: Sequence[Sequence[int]],
    weights_path: str | Path | None = None,
    limits: Limits = Limits(),
    progress: bool = True,
    label: str = "replications",
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
) -> SandboxResult:
    """:func:`~warehouse_marl.evaluation.harness.run_policy_file` on Ray: one actor task per (scenario, seed).

    The driver reads and hashes the files once, starts one policy host (a Ray actor holding a
    :class:`~warehouse_marl.evaluation.harness.PolicyHarness`) per CPU of the cluster, at most one per
    replication, and hands each free host the next replication. How the guarantees of the harness carry over
    is in the module docstring.

    Returns:
        As ``run_policy_file``: the measures per replication in seed order (identical to it), the files'
        sha256, the wall time on the driver's clock, ``workers``: the policy hosts used, and ``compute``: per
        scenario, the summary of every decision's times as each host's harness measured them.

    Raises:
        ValueError: Bad arguments (missing file, unequal lengths).
        SubmissionRejected: The policy failed, or the run passed ``limits.total_s``; every host has been
            stopped.
        BackendError: Ray is missing or unreachable, a node runs another ``warehouse_marl`` version, or a host
            ran bytes of another sha256 than the driver read.
    """
    check_policy_path(policy_file)
    if memory_limit is not None and memory_limit <= 0:
        raise ValueError(f"memory_limit must be > 0 bytes or None, got {memory_limit}")
    if len(seeds) != len(scenarios) or not scenarios or not all(len(s) for s in seeds):
        raise ValueError(f"need one non-empty seed list per scenario, got {len(seeds)} for {len(scenarios)} scenarios")
    import hashlib

    path, policy_bytes, weights, weights_bytes = read_policy_files(policy_file, weights_path)
    policy_sha = hashlib.sha256(policy_bytes).hexdigest()
    weights_sha = None if weights_bytes is None else hashlib.sha256(weights_bytes).hexdigest()
    scenarios = list(scenarios)
    for scenario in scenarios:
        scenario.load_map()  # a missing or changed map is our error, raised here (MapError), not the policy's
    jobs = [(k, int(seed)) for k, scenario_seeds in enumerate(seeds) for seed in scenario_seeds]
    start = time.monotonic()
    name = path.name
    with ray_session(backend) as ray:
        files = ray.put((name, policy_bytes, None if weights is None else weights.name, weights_bytes))
        host_class = ray.remote(_PolicyHost).options(
            num_cpus=1, max_restarts=backend.max_retries, max_task_retries=backend.max_retries)
        hosts = [host_class.remote(__version__, scenarios, limits, memory_limit)
                 for _ in range(min(cluster_cpus(ray), len(jobs)))]
        results: list = [None] * len(jobs)
        queue = list(range(len(jobs)))[::-1]
        running: dict = {}  # ObjectRef -> (host, job id)

        def hand_out(host) -> None:
            if queue:
                job_id = queue.pop()
                running[host.run.remote(job_id, *jobs[job_id], [files])] = (host, job_id)

        def failure(job_id: int, exc: BaseException) -> BaseException:
            reason, cause = failure_reason(ray, exc, backend.max_retries)
            if isinstance(cause, (SubmissionRejected, BackendError)):
                return type(cause)(str(cause))
            k, seed = jobs[job_id]
            return SubmissionRejected(f"{name}: scenario {scenarios[k].id}, seed {seed}: {reason}")

        try:
            for host in hosts:
                hand_out(host)
            with _progress_bar(len(jobs), progress, label, "rep") as bar:
                while running:
                    ready, _ = ray.wait(list(running), num_returns=1, timeout=1.0)
                    for ref in ready:
                        host, job_id = running.pop(ref)
                        try:
                            results[job_id] = ray.get(ref)
                        except ray.exceptions.RayError as exc:
                            raise failure(job_id, exc) from None
                        bar.update(1)
                        hand_out(host)
                    if running and time.monotonic() - start > limits.total_s:
                        raise SubmissionRejected(
                            f"{name}: the run passed its total time limit of {limits.total_s:g} s after "
                            f"{bar.n} of {len(jobs)} replications; stopped"
                        )
        finally:
            for ref in running:
                with contextlib.suppress(Exception):
                    ray.cancel(ref)
            _close_hosts(ray, hosts)
    for _, row, _, ran_policy, ran_weights, _ in results:
        if (ran_policy, ran_weights) != (policy_sha, weights_sha):
            raise BackendError(f"a policy host ran {name} of sha256 {ran_policy}, not the {policy_sha} read here")
    result_rows, truncated, i = [], [], 0
    for scenario_seeds in seeds:
        n = len(scenario_seeds)
        result_rows.append([r[1] for r in results[i : i + n]])
        truncated.append(sum(r[2] for r in results[i : i + n]))
        i += n
    return SandboxResult(result_rows, truncated, time.monotonic() - start, policy_sha, weights_sha,
                         workers=len(hosts), compute=scenario_compute([r[5] for r in results], [len(s) for s in seeds]))


def _close_hosts(ray, hosts: list, timeout_s: float = 30.0) -> None:
    """Close every policy host (workers stopped, scratch removed), then end the actors."""
    closing = []
    for host in hosts:
        with contextlib.suppress(Exception):
            closing.append(host.close.remote())
    with contextlib.suppress(Exception):
        ray.wait(closing, num_returns=len(closing), timeout=timeout_s)
    for host in hosts:
        with contextlib.suppress(Exception):
            ray.kill(host)


__all__ = [
    "BACKENDS", "DEFAULT_MAX_RETRIES", "RAY_INSTALL", "BackendError", "RayBackend", "RayPool", "ReplicationFailed",
    "cluster_cpus", "failure_reason", "import_ray", "ray_session", "resolve_backend", "run_policy_file_on_ray",
    "run_tasks",
]
