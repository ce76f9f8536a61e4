"""Run a user's policy file in separate, contained processes, with time and memory limits.

A submission is a Python file that defines ``make_policy(weights_path)``
(``leaderboard/README.md`` documents the contract). :func:`run_policy_file`
splits the roles:

- The **parent** (this process, a :class:`PolicyHarness`) runs every
  replication's simulation, computes the measures and holds the clock. For
  each dispatch request it sends the request to a worker and applies the
  choice that comes back with ``sim.dispatch``, which validates it.
- A **worker** (:mod:`warehouse_marl.evaluation.worker`, a process started
  with ``spawn``) imports the file and holds only the policy. It receives each
  :class:`~warehouse_marl.core.DispatchRequest` over a pipe, with the map and
  route table sent by reference and every array made read-only
  (:mod:`warehouse_marl.evaluation.wire`), and returns the choice as plain
  data, with the simulator forks the policy made (its look-ahead, information
  and not a measure).

So nothing a policy does in its own process (patching ``Simulation.metrics``,
these modules, or ``time.monotonic``) changes a measure or a time limit: the
parent's clock times each call and kills a worker whose call runs past its
limit. The parent reads the worker's messages with an unpickler that accepts no
class at all. Each worker is contained (its own process group, a memory limit,
its output to a log, an empty working directory) and runs its own copy of the
file's and the weights' bytes as hashed before the run.

A policy that raises, runs out of memory, returns something that is not an
unassigned task id or a :class:`~warehouse_marl.core.Decision` with valid
waypoints (:class:`~warehouse_marl.core.InvalidDecision`), or kills its own
process is rejected: :class:`~warehouse_marl.evaluation.rejection.SubmissionRejected`,
with one line that says where and what.

No process the policy starts outlives the run: while a harness is open its
process is the child subreaper (on Linux), and at close and on every rejection
it kills every descendant of its workers, including those that left the
worker's group with ``setsid`` or a double fork (:mod:`warehouse_marl.evaluation.reaper`).

This is isolation, not a security sandbox: the worker runs with the user's
permissions and can still read and write any file they can (the board itself,
by its absolute path) and use the network while the run lasts. The guarantee is
about the measures, the clock, the terminal, and no process left behind.

Results do not depend on the number of workers: every replication gets a
fresh policy from ``make_policy`` and a generator from the replication's own
policy stream, exactly as :meth:`warehouse_marl.core.Simulation.run` does, so a
replication is a pure function of (policy file, scenario, seed).
"""

from __future__ import annotations

import hashlib
import multiprocessing
import shutil
import sys
import tempfile
import time
from collections import deque
from dataclasses import dataclass, field
from multiprocessing.connection import wait
from pathlib import Path
from typing import Callable, Sequence

from warehouse_marl.core import InvalidDecision, Replication, open_replication
from warehouse_marl.core.config import LIFELONG_DEFAULTS
from warehouse_marl.core.scenarios import Scenario
from warehouse_marl.core.sim import Simulation
from warehouse_marl.evaluation import reaper
from warehouse_marl.evaluation.compute import compute_summary
from warehouse_marl.evaluation.limits import (
    PHASE_DECIDE,
    PHASE_IDLE,
    PHASE_IMPORT,
    PHASE_MAKE,
    PHASE_RESET,
    PHASE_WORDS,
    Limits,
    process_cpu_ns,
    where,
)
from warehouse_marl.evaluation.policy_file import check_policy_path, read_policy_files
from warehouse_marl.evaluation.rejection import REPR_LIMIT, SubmissionRejected, one_line, short_repr
from warehouse_marl.evaluation.wire import TooManyWaypoints, choice_from_plain, dumps_request, loads_plain
from warehouse_marl.evaluation.worker import DEFAULT_MEMORY_LIMIT, keep_log, kill_group, spawn_worker

# The message that ends each phase.
_EXPECTED = {PHASE_IMPORT: "ready", PHASE_MAKE: "made", PHASE_RESET: "reset", PHASE_DECIDE: "choice"}
_POLL_S = 0.02  # how often the parent checks the limits while it waits for results


@dataclass(frozen=True)
class SandboxResult:
    """What :func:`run_policy_file` measured.

    Attributes:
        per_replication: Per scenario (in the given order), the replications in
            seed order: ``{"seed", "traffic", "distance", "makespan", "mft",
            "forks", "decisions"}``, as :func:`warehouse_marl.evaluation.run_replication`
            gives them (``forks``: simulator forks made inside the policy's calls); a lifelong
            scenario's rows have its lifelong measures too (``Metrics.summary``).
        truncated: Per scenario, how many replications hit ``max_steps``.
        wall_time_s: Wall-clock seconds of the whole run (workers' start included).
        policy_sha256: The sha256 of the policy file's bytes as read before the run (the bytes that ran).
        weights_sha256: The same of the weights file, ``None`` without one.
        workers: The worker processes that held the policy (on Ray, the policy hosts); ``None`` if not told.
        compute: Per scenario (in the same order), :func:`~warehouse_marl.evaluation.compute.compute_summary` of
            every decision of its replications: the worker's CPU milliseconds and the round trip's wall
            milliseconds per decision, measured by the parent (:mod:`warehouse_marl.evaluation.compute`);
            ``decisions`` is the sum of the rows' ``"decisions"``. Empty if not measured.
    """

    per_replication: list[list[dict]]
    truncated: list[int]
    wall_time_s: float
    policy_sha256: str = ""
    weights_sha256: str | None = None
    workers: int | None = None
    compute: list[dict] = field(default_factory=list)


def scenario_compute(times: Sequence[tuple[Sequence[float], Sequence[float]]], counts: Sequence[int]) -> list[dict]:
    """Per scenario, the compute summary of its replications' decisions.

    Args:
        times: Per replication, in the order the scenarios' seeds were run, ``(cpu ms list, wall ms list)``.
        counts: Replications per scenario.
    """
    out, i = [], 0
    for n in counts:
        cpu = [v for one in times[i : i + n] for v in one[0]]
        wall = [v for one in times[i : i + n] for v in one[1]]
        out.append(compute_summary(cpu, wall))
        i += n
    return out


def _start_replication(scenario: Scenario, seed: int) -> Replication:
    """A replication waiting at its first dispatch request, on the engine :func:`open_replication` picks.

    Of it the harness uses only ``sim.request`` (the pending request, ``None``
    once the replication is over), ``sim.dispatch(choice)`` (applies a choice,
    :class:`~warehouse_marl.core.InvalidDecision` for an invalid one),
    ``sim.metrics()`` and ``sim.policy_seed`` (the seed of the policy's
    generator): the :class:`~warehouse_marl.core.Replication` interface.
    """
    return open_replication(scenario.simulation(seed))


def _warm_engine(scenarios: Sequence[Scenario]) -> None:
    """Load (or, after an install, compile) the compiled engine before any worker's clock runs: a first compile
    takes seconds, which must not count against a policy's time limits. One run of the kernel compiles it for
    every replication (the types of its arguments are the same on every map)."""
    if scenarios:  # a lifelong scenario warms with a batch on its map: the same kernel, not a 5,000-step run
        scenario = scenarios[0]
        config = scenario.config.replace(**LIFELONG_DEFAULTS) if scenario.config.lifelong else scenario.config
        Simulation(scenario.load_map(), config, 0).run_std()


@dataclass
class _Worker:
    """The parent's handle on one worker, and the replication it is running (simulation and clock are here)."""

    process: multiprocessing.process.BaseProcess
    conn: object
    phase: int = PHASE_IDLE  # waiting for: 0 boot (or nothing), else the call the worker is in
    started: float = 0.0  # the parent's time.monotonic() when that call began
    job: tuple[int, int, int] | None = None  # (job id, scenario index, seed) being run
    sim: Replication | None = None
    decision: int = 0
    forks: int = 0
    t: int = -1
    amr: int = -1
    cpu0: int | None = None  # the worker's CPU clock (ns) when the current decision began
    wall0: int = 0  # the parent's perf_counter_ns then
    cpu1: int | None = None  # and when its answer arrived
    wall1: int = 0
    cpu_ms: list = field(default_factory=list)  # the replication's decisions' CPU ms so far
    wall_ms: list = field(default_factory=list)  # and wall ms
    choices: list | None = None  # the choices applied, when the harness records them
    finished: bool = False  # sent the stop message
    booted: bool = False  # sent "booted" (accepted once)
    ready: bool = False  # imported the file: can take a replication


class PolicyHarness:
    """The parent's side of a sandboxed run: contained workers that hold the policy; the simulation, the measures
    and the clock here.

    :func:`run_policy_file` makes one, runs every replication through it and closes it. The Ray backend
    (:mod:`warehouse_marl.evaluation.backends`) keeps one per Ray actor and runs one replication per Ray task
    through it, so a worker's start (a fresh interpreter, the maps, the route tables, the file's import) is paid
    once per actor, not once per replication. Either way it is the same code: the same containment, the same
    wire, the same checks of every choice and the same clock.

    Args:
        policy_name: The file name the workers' copies get (and the messages name).
        policy_bytes: The file's bytes, read once by the caller: hashed here, and what every worker runs.
        weights_name: The weights file's name, ``None`` without one.
        weights_bytes: Its bytes.
        scenarios: The scenarios (registered or custom) whose maps the workers load; jobs name them by index.
        workers: Worker processes to start, ``>= 1``.
        limits: Time limits, measured by this process's clock and enforced by killing the worker.
        memory_limit: Each worker's address-space limit in bytes (``RLIMIT_AS``), ``None`` for none.
        record_choices: Keep every choice applied (:attr:`choices`, for a replay); off by default, and then it
            costs nothing.

    Attributes:
        times: After each :meth:`run`, per job in its order, ``(cpu ms, wall ms)``: one value per decision each,
            measured from this side (:mod:`warehouse_marl.evaluation.compute`).
        choices: With ``record_choices``, after each :meth:`run`, per job, the choices applied in order as plain
            data (an ``int`` task id or a :class:`~warehouse_marl.core.Decision` with a list of ``(row, col)``
            tuples); else ``None``.
        policy_sha256: The sha256 of ``policy_bytes``.
        weights_sha256: The sha256 of ``weights_bytes``, ``None`` without weights.
        start: This process's ``time.monotonic()`` when the harness was made (the total limit counts from it).
    """

    def __init__(
        self,
        policy_name: str,
        policy_bytes: bytes,
        weights_name: str | None,
        weights_bytes: bytes | None,
        scenarios: Sequence[Scenario],
        workers: int = 1,
        limits: Limits = Limits(),
        memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
        record_choices: bool = False,
    ) -> None:
        if workers < 1:
            raise ValueError(f"workers must be >= 1, got {workers}")
        if memory_limit is not None and memory_limit <= 0:
            raise ValueError(f"memory_limit must be > 0 bytes or None, got {memory_limit}")
        if (weights_name is None) != (weights_bytes is None):
            raise ValueError("weights_name and weights_bytes go together")
        self.name = policy_name
        self.scenarios = list(scenarios)
        self.limits = limits
        self.memory_limit = memory_limit
        self.record_choices = bool(record_choices)
        self.times: list[tuple[list[float], list[float]]] = []
        self.choices: list[list] | None = None
        self.policy_sha256 = hashlib.sha256(policy_bytes).hexdigest()
        self.weights_sha256 = None if weights_bytes is None else hashlib.sha256(weights_bytes).hexdigest()
        _warm_engine(self.scenarios)
        self.start = time.monotonic()
        self._pool: list[_Worker] = []
        self._logs: list[Path] = []
        self._rejected = False
        self._closed = False
        self._entered = False
        self._scratch = Path(tempfile.mkdtemp(prefix="warehouse-marl-submit-"))
        self._since, self._entered = reaper.enter(), True  # the child subreaper while any harness is open
        try:
            for i in range(workers):
                process, conn, log = spawn_worker(self._scratch, i, policy_name, policy_bytes, weights_name,
                                                  weights_bytes, self.scenarios, memory_limit)
                self._logs.append(log)
                self._pool.append(_Worker(process, conn))
                reaper.spawned(self._pids())  # before the policy's code can run: our other children are known
        except BaseException:
            self.close()
            raise

    @property
    def alive(self) -> bool:
        """Whether more replications can be run (not closed, nothing rejected)."""
        return not (self._closed or self._rejected)

    def run(
        self,
        jobs: Sequence[tuple[int, int]],
        progress: bool = False,
        label: str = "replications",
        stop_when_done: bool = False,
    ) -> tuple[list[dict], list[bool]]:
        """Run replications through the workers, each worker one at a time, as they come free.

        Args:
            jobs: ``(scenario index, seed)`` pairs.
            progress: Show a tqdm progress bar on stderr.
            label: Its description.
            stop_when_done: Tell each worker to exit once no job is left for it (the last run of a harness);
                otherwise the workers wait, idle and off the clock, for the next :meth:`run`.

        Returns:
            ``(rows, truncated flags)`` in the order of ``jobs``: ``{"seed", "traffic", "distance", "makespan",
            "mft", "forks", "decisions"}`` as :func:`warehouse_marl.evaluation.run_replication` gives them.

        Raises:
            SubmissionRejected: The policy failed; every worker and its children have been stopped and the
                harness can run nothing more.
            RuntimeError: The harness was closed, or an earlier run was rejected.
        """
        if not self.alive:
            raise RuntimeError("this policy harness was closed or has rejected the policy; make a new one")
        run = _Run(self, jobs, stop_when_done)
        from tqdm import tqdm

        try:
            run.start_idle_workers()
            with tqdm(total=len(run.jobs), desc=label, unit="rep", file=sys.stderr, disable=not progress,
                      dynamic_ncols=True) as bar:
                run.until_done(bar.update)
        except SubmissionRejected as exc:
            self._stop_workers()
            kept = keep_log(self._logs)
            if kept is not None:
                raise SubmissionRejected(f"{exc} (the policy's output: {kept})") from None
            raise
        except BaseException:  # Ctrl-C, or our own error: the workers are in an unknown state, stop them
            self._stop_workers()
            raise
        self.times = run.times
        self.choices = run.choices
        return run.rows, run.flags

    def _pids(self) -> list[int]:
        return [w.process.pid for w in self._pool if w.process.pid is not None]

    def _kill_all(self) -> None:
        """Kill every worker, its group and every descendant of it (a new session's too: :mod:`.reaper`)."""
        pids = self._pids()
        reaper.sweep(pids, self._since)  # first, while the parent links still lead from the workers
        for worker in self._pool:
            kill_group(worker.process)
        reaper.sweep(pids, self._since)

    def _stop_workers(self) -> None:
        """After a rejection or an error mid-run: kill every worker and all it started; the harness runs nothing
        more."""
        self._rejected = True
        self._kill_all()
        for worker in self._pool:
            worker.process.join(5)
        reaper.reap_orphans(self._since)

    def close(self) -> None:
        """Stop every worker (a clean exit first where one was told to stop) and remove the scratch folder."""
        if self._closed:
            return
        self._closed = True
        for worker in self._pool:
            if worker.finished and worker.job is None and not self._rejected:
                worker.process.join(2)  # a clean exit first
        self._kill_all()  # then whatever they left behind, in their group or not
        for worker in self._pool:
            worker.process.join(5)
            worker.conn.close()
        if self._entered:
            reaper.reap_orphans(self._since)
            reaper.leave(self._pids())
            self._entered = False
        shutil.rmtree(self._scratch, ignore_errors=True)

    def __enter__(self) -> "PolicyHarness":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _start_clocks(worker: _Worker) -> None:
    """Start the clocks of ``worker``'s decision: its CPU clock (:func:`process_cpu_ns`) and the parent's wall."""
    worker.cpu0, worker.wall0 = process_cpu_ns(worker.process.pid), time.perf_counter_ns()


class _Run:
    """One :meth:`PolicyHarness.run`: its jobs and their results, and the parent's side of the protocol.

    Each worker goes through the phases of :data:`_EXPECTED`: it is given a job (:meth:`give_job`: make, reset,
    first request), then sent one request after another (:meth:`next_request`); every message it sends back is
    checked against the phase it is in (:meth:`handle`), and :meth:`watch_clock` stops a call that runs too long.
    Every failure is raised as :class:`SubmissionRejected`; the harness then stops all workers.
    """

    def __init__(self, harness: PolicyHarness, jobs: Sequence[tuple[int, int]], stop_when_done: bool) -> None:
        self.harness = harness
        self.scenarios, self.limits, self.name = harness.scenarios, harness.limits, harness.name
        self.pool = harness._pool
        self.jobs = [(int(k), int(seed)) for k, seed in jobs]
        self.rows: list = [None] * len(self.jobs)
        self.flags: list = [False] * len(self.jobs)
        self.times: list = [None] * len(self.jobs)
        self.choices: list | None = [None] * len(self.jobs) if harness.record_choices else None
        self.queue = deque(range(len(self.jobs)))
        self.stop_when_done = stop_when_done
        self.done = 0

    # ----------------------------------------------------------------------- giving out jobs and requests
    def start_idle_workers(self) -> None:
        """Give a job to each worker an earlier run left idle; the others get theirs on their "ready"."""
        for worker in self.pool:
            if worker.ready and worker.job is None and not worker.finished:
                self.give_job(worker)

    def give_job(self, worker: _Worker) -> None:
        """Start the next replication on ``worker``; with none left, stop it or leave it idle, off the clock."""
        if self.queue:
            job_id = self.queue.popleft()
            k, seed = self.jobs[job_id]
            sim = _start_replication(self.scenarios[k], seed)
            worker.job, worker.sim = (job_id, k, seed), sim
            worker.decision, worker.forks = 1, 0
            worker.cpu_ms, worker.wall_ms = [], []
            worker.choices = [] if self.choices is not None else None
            request = sim.request  # every replication asks at t = 0; the worker answers after make and reset
            worker.t, worker.amr = int(request.time), int(request.amr)
            self.send(worker, ("start", seed, sim.policy_seed, request), PHASE_MAKE)
        elif self.stop_when_done:
            worker.job, worker.sim, worker.finished = None, None, True
            self.send(worker, None, PHASE_IDLE)
        else:  # idle until the next run: off the clock (phase idle), ready for a "start"
            worker.job, worker.sim, worker.phase = None, None, PHASE_IDLE

    def next_request(self, worker: _Worker) -> bool:
        """Send the next request; ``False`` when the replication is over."""
        request = worker.sim.request
        if request is None:
            return False
        worker.decision += 1
        worker.t, worker.amr = int(request.time), int(request.amr)
        self.send(worker, ("decide", request), PHASE_DECIDE)
        return True

    @staticmethod
    def send(worker: _Worker, message, phase: int) -> None:
        """Send ``message`` and start the clock of the call it begins (``phase``)."""
        data = dumps_request(message)
        worker.phase, worker.started = phase, time.monotonic()
        if phase == PHASE_DECIDE:  # a decision's clocks: the last thing before the request goes out
            _start_clocks(worker)
        try:
            worker.conn.send_bytes(data)
        except OSError:  # the worker died just now: its pipe reports EOF at the next wait, with the details
            pass

    # ----------------------------------------------------------------------- the loop
    def until_done(self, advance: Callable[[int], object]) -> None:
        """Answer the workers' messages and watch the clock until every job is done; ``advance(1)`` per job."""
        while self.done < len(self.jobs):
            active = [w for w in self.pool if not w.finished]
            for conn in wait([w.conn for w in active], timeout=_POLL_S):
                worker = next(w for w in active if w.conn is conn)
                if self.handle(worker, self.receive(worker)):
                    self.done += 1
                    advance(1)
            self.watch_clock()

    def receive(self, worker: _Worker):
        """The message ``worker`` sent, read as plain data; a dead worker or a message of a class is rejected."""
        try:
            data = worker.conn.recv_bytes()
            if worker.phase == PHASE_DECIDE:  # the decision's clocks stop as soon as its answer is here
                worker.cpu1, worker.wall1 = process_cpu_ns(worker.process.pid), time.perf_counter_ns()
        except (EOFError, OSError):
            worker.process.join(5)
            raise self.reject(worker, f"the worker process died (exit code {worker.process.exitcode}); "
                                      "did the policy exit or crash the interpreter?") from None
        try:
            return loads_plain(data)
        except Exception as exc:
            raise self.reject(worker, f"the worker sent a message that is not plain data: {exc}") from None

    def handle(self, worker: _Worker, message) -> bool:
        """Act on one message; ``True`` when a replication finished."""
        if not isinstance(message, tuple) or not message or not isinstance(message[0], str):
            raise self.reject(worker, f"the worker sent a malformed message {short_repr(message)}")
        kind = message[0]
        if kind == "error" and len(message) == 2:
            raise self.reject(worker, str(message[1])) if worker.job is not None or worker.phase != PHASE_IMPORT \
                else SubmissionRejected(one_line(str(message[1])))
        if kind == "booted" and worker.phase == PHASE_IDLE and worker.job is None and not worker.finished \
                and not worker.booted:
            worker.booted = True
            worker.phase, worker.started = PHASE_IMPORT, time.monotonic()
            return False
        if kind != _EXPECTED.get(worker.phase):
            raise self.reject(worker, f"the worker sent an unexpected message {short_repr(kind)}")
        if kind == "ready":
            worker.phase, worker.ready = PHASE_IDLE, True
            self.give_job(worker)
            return False
        if kind in ("made", "reset"):  # the worker goes on by itself: the next call's clock starts now
            has_reset = kind == "made" and len(message) == 2 and message[1] is True
            worker.phase, worker.started = (PHASE_RESET if has_reset else PHASE_DECIDE), time.monotonic()
            if worker.phase == PHASE_DECIDE:  # the first decision: make_policy and reset are not in its time
                _start_clocks(worker)
            return False
        if kind == "choice":
            self.apply_choice(worker, message)
        if self.next_request(worker):
            return False
        self.finish_replication(worker)
        return True

    def apply_choice(self, worker: _Worker, message: tuple) -> None:
        """Check a ``("choice", plain, repr_text, forks)`` message and apply the choice to the simulation."""
        if len(message) != 4 or type(message[3]) is not int or message[3] < 0 or not isinstance(message[2], str):
            raise self.reject(worker, f"the worker sent a malformed choice {short_repr(message)}")
        _, plain, text, forks = message
        worker.forks += forks
        try:
            choice = choice_from_plain(plain)
        except TooManyWaypoints as exc:
            raise self.reject(worker, f"the worker sent a choice of {exc}") from None
        except ValueError:
            raise self.reject(worker, f"the worker sent a malformed choice {short_repr(plain)}") from None
        try:
            worker.sim.dispatch(choice)
        except InvalidDecision as exc:
            raise self.reject(worker, f"the policy returned {one_line(text, REPR_LIMIT + 40)}, which is not a "
                                      f"valid choice: {one_line(exc)}") from None
        wall_ms = (worker.wall1 - worker.wall0) / 1e6
        cpu = None if worker.cpu0 is None or worker.cpu1 is None else (worker.cpu1 - worker.cpu0) / 1e6
        worker.wall_ms.append(wall_ms)
        worker.cpu_ms.append(wall_ms if cpu is None or cpu < 0 else cpu)  # no CPU clock: the wall time
        if worker.choices is not None:
            worker.choices.append(choice)

    def finish_replication(self, worker: _Worker) -> None:
        """Record the measures of ``worker``'s replication, which is over, and give it the next job."""
        metrics = worker.sim.metrics()
        job_id = worker.job[0]
        self.rows[job_id] = {"seed": int(worker.job[2]), **metrics.summary(), "forks": worker.forks,
                             "decisions": worker.decision}
        self.flags[job_id] = bool(metrics.truncated)
        self.times[job_id] = (worker.cpu_ms, worker.wall_ms)
        if self.choices is not None:
            self.choices[job_id] = worker.choices
        worker.phase = PHASE_IDLE
        self.give_job(worker)

    def watch_clock(self) -> None:
        """Stop a worker whose call ran past its limit, and the run past its total; each is a rejection."""
        now = time.monotonic()
        limits = self.limits
        for worker in self.pool:
            phase = worker.phase
            if phase and not worker.finished and now - worker.started > limits.for_phase(phase):
                kill_group(worker.process)
                raise self.reject(worker, f"{PHASE_WORDS[phase]} ran past its time limit of "
                                          f"{limits.for_phase(phase):g} s; the worker was stopped")
        if now - self.harness.start > limits.total_s:
            raise SubmissionRejected(
                f"{self.name}: the run passed its total time limit of {limits.total_s:g} s after "
                f"{self.done} of {len(self.jobs)} replications; stopped"
            )

    # ----------------------------------------------------------------------- rejections
    def where(self, worker: _Worker) -> str:
        """Where ``worker`` is in the run, for a rejection: the replication and decision, or its start."""
        if worker.job is None:
            return "while importing the file (before any replication)" if worker.phase == PHASE_IMPORT \
                else "while starting"
        _, k, seed = worker.job
        return where(self.scenarios[k].id, seed, worker.decision, worker.t, worker.amr, worker.phase or PHASE_DECIDE)

    def reject(self, worker: _Worker, what: str) -> SubmissionRejected:
        """The rejection of the policy for ``what`` it did, where ``worker`` is in the run (raised by the caller)."""
        return SubmissionRejected(f"{self.name}: {self.where(worker)}: {one_line(what)}")


def run_policy_file(
    policy_file: str | Path,
    scenarios: Sequence[Scenario],
    seeds: Sequence[Sequence[int]],
    weights_path: str | Path | None = None,
    workers: int = 1,
    limits: Limits = Limits(),
    progress: bool = True,
    label: str = "replications",
    memory_limit: int | None = DEFAULT_MEMORY_LIMIT,
) -> SandboxResult:
    """Run a submission file's policy on each scenario's seeds, in ``workers`` processes.

    The simulation, the measures and the clock stay in this process; each
    worker holds only the policy and answers one request at a time. The file
    and the weights are read and hashed once, before the run, and each worker
    runs its own copy of those bytes from a scratch folder (so a file that
    changes itself, or the original, changes nothing). The parent's side is a
    :class:`PolicyHarness`.

    Args:
        policy_file: The ``.py`` file defining ``make_policy(weights_path)``.
        scenarios: The scenarios (registered or custom).
        seeds: Per scenario, the seeds to run, in order.
        weights_path: A file passed to ``make_policy`` (as the absolute path of the worker's copy), or ``None``.
        workers: Worker processes, ``>= 1`` (at most one per replication is started).
        limits: Time limits, measured by this process's clock and enforced by killing the worker.
        progress: Show a tqdm progress bar on stderr.
        label: The progress bar's description.
        memory_limit: Each worker's address-space limit in bytes (``RLIMIT_AS``), ``None`` for none.

    Returns:
        The measures per replication, in seed order, whatever ``workers`` is, and the files' sha256.

    Raises:
        ValueError: Bad arguments (missing file, ``workers < 1``, unequal lengths).
        SubmissionRejected: The policy failed; every worker and its children have been stopped.
    """
    check_policy_path(policy_file)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if memory_limit is not None and memory_limit <= 0:
        raise ValueError(f"memory_limit must be > 0 bytes or None, got {memory_limit}")
    if len(seeds) != len(scenarios) or not scenarios or not all(len(s) for s in seeds):
        raise ValueError(f"need one non-empty seed list per scenario, got {len(seeds)} for {len(scenarios)} scenarios")
    path, policy_bytes, weights, weights_bytes = read_policy_files(policy_file, weights_path)
    scenarios = list(scenarios)
    for scenario in scenarios:
        scenario.load_map()  # a missing or changed map is our error, raised here (MapError), not the policy's
    jobs = [(k, int(seed)) for k, scenario_seeds in enumerate(seeds) for seed in scenario_seeds]
    harness = PolicyHarness(path.name, policy_bytes, None if weights is None else weights.name, weights_bytes,
                            scenarios, min(workers, len(jobs)), limits, memory_limit)
    try:
        rows, flags = harness.run(jobs, progress, label, stop_when_done=True)
        times = harness.times
    finally:
        harness.close()
    result_rows, truncated, i = [], [], 0
    for scenario_seeds in seeds:
        n = len(scenario_seeds)
        result_rows.append(rows[i : i + n])
        truncated.append(sum(flags[i : i + n]))
        i += n
    return SandboxResult(result_rows, truncated, time.monotonic() - harness.start, harness.policy_sha256,
                         harness.weights_sha256, min(workers, len(jobs)),
                         scenario_compute(times, [len(s) for s in seeds]))


__all__ = ["PolicyHarness", "SandboxResult", "run_policy_file", "scenario_compute"]
