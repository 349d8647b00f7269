"""Running the staged recipe's jobs: in this process, on a local pool of worker processes, or on Ray.

Every seed's run (`SeedRun`) hands out the jobs of its current stage; the scheduler runs whatever is ready
across all seeds, up to `jobs` at a time, and gives each result back to its seed, which then hands out the
next stage. So skills of one round, and whole seeds, train side by side, and a set takes about the time of
its longest chain of dependent jobs.

The local pool starts one `spawn`ed process per job (nothing inherited from the parent, torch on
`threads` threads): a job that fails, or whose process is killed, fails alone; the jobs of its seed that
depend on it are skipped and named, the other seeds go on. Workers die with the parent (Linux
`PR_SET_PDEATHSIG`: they get SIGTERM, so a training checkpoints first), and Ctrl-C stops every worker the
same way, so a killed run resumes every job with `--resume`. Jobs are deterministic (each reads only its
inputs on disk), so with one thread per job the results equal the sequential run's.

With Ray (`pip install 'sicdsl[ray]'`) the same jobs run as Ray tasks, each reserving `threads` CPUs, on a
local instance started on demand or on an existing cluster (`--ray-address`). The jobs read and write the run
folder directly, so on a cluster `--out` must lie on a file system every node mounts at the same path (NFS or
similar); nodes whose sicdsl, torch or MuJoCo versions differ from the driver's are refused, with the
versions named.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import signal
import sys
import threading
import traceback
from dataclasses import dataclass
from multiprocessing.connection import wait
from pathlib import Path
from typing import Callable

from sicdsl.chaining.recipe import Job, RunSpec, SeedRun, run_job
from sicdsl.errors import SicError, Terminated

JOB_MEMORY_BASE = 600 * 2**20
"""Memory of a job besides its replay buffer: Python, torch, MuJoCo, the networks and one scene (measured
about 450-550 MB resident for a training job of the blocks specs)."""


class JobsError(SicError):
    """The jobs cannot be run as asked (too many for the memory, Ray missing or of other versions)."""


@dataclass
class Failure:
    """A job that failed after its retries."""

    job: Job
    error: str
    log: Path | None
    bug: bool
    """Not a SicError: a fault of the program, not of the input."""
    skipped: list[str]
    """What of its seed was skipped because it depends on the job."""


def log_path(run: RunSpec, job: Job) -> Path | None:
    """Where a job's own log is (a training's train.log), None for the others."""
    return Path(run.out) / job.operator / "train.log" if job.kind == "train" else None


def replay_bytes(obs_dim: int, goal_dim: int, act_dim: int, episode_length: int, buffer_size: int) -> int:
    """Bytes of a full replay buffer (float32 observations and achieved goals of T+1 steps, goals and actions of
    T steps, per stored episode)."""
    per_episode = 4 * ((episode_length + 1) * (obs_dim + goal_dim) + episode_length * (goal_dim + act_dim))
    return (buffer_size // episode_length) * per_episode


def available_memory() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (None where there is none)."""
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    return None


def check_memory(jobs: int, per_job: int, what: str) -> None:
    """Refuse `jobs` jobs of `per_job` bytes each that do not fit in the memory available now."""
    free = available_memory()
    if free is not None and jobs > 1 and jobs * per_job > free:
        fits = max(1, free // per_job)
        raise JobsError(f"--jobs {jobs} needs about {jobs * per_job / 2**30:.1f} GiB ({per_job / 2**30:.2f} GiB per "
                        f"job: {what}), but {free / 2**30:.1f} GiB are available; use --jobs {fits}, or a smaller "
                        "--config buffer_size")


def default_threads(jobs: int) -> int:
    """Torch threads per job: the cores shared out among the jobs (at least one)."""
    return max(1, (os.cpu_count() or 1) // max(1, jobs))


# ---- the worker side ------------------------------------------------------------------------------------------------
def _die_with_parent() -> None:
    """Ask Linux to send this process SIGTERM when its parent dies (a training then checkpoints and exits)."""
    if sys.platform.startswith("linux"):
        import ctypes

        try:
            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass
        if os.getppid() == 1:  # the parent died before the call
            os._exit(1)


def _library_log_to_train_logs() -> None:
    """As in the CLI's own process: the library's log records go to each run's train.log, not to the worker's
    stderr (where another library's logging set-up would print them with its prefix to the user's terminal)."""
    logging.getLogger("sicdsl").propagate = False


def _outcome(run: RunSpec, job: Job) -> tuple:
    """("ok", result) or ("error", message, is_bug) of one job."""
    try:
        return ("ok", run_job(run, job))
    except SicError as e:
        return ("error", str(e), False)
    except Exception as e:  # noqa: BLE001 - reported to the parent, which decides
        return ("error", f"{type(e).__name__}: {e}\n{traceback.format_exc()}", True)


def _exit_on_sigterm(signum: int, frame) -> None:
    raise SystemExit(128 + signum)


def _worker(conn, threads: int) -> None:
    """A pool worker: runs the jobs it receives one at a time until it receives None."""
    _die_with_parent()
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the parent stops the workers (SIGTERM) on Ctrl-C
    # SIGTERM ends the worker through the interpreter's exit (a training checkpoints first and then delivers it
    # here), so that what its libraries hold is released, not reported as leaked by the resource tracker
    signal.signal(signal.SIGTERM, _exit_on_sigterm)
    os.setpgrp()  # a stop sent to the command's process group (`timeout`, a batch system) reaches the parent alone,
    # which stops each worker once: a second SIGTERM would make a training skip its checkpoint
    _library_log_to_train_logs()
    import torch

    torch.set_num_threads(threads)
    while True:
        try:
            work = conn.recv()
        except (EOFError, OSError):
            return
        if work is None:
            return
        conn.send(_outcome(*work))


# ---- the schedulers -------------------------------------------------------------------------------------------------
class Scheduler:
    """Runs the seeds' jobs as they become ready; subclasses say where a job runs."""

    def __init__(self, seeds: list[SeedRun], retries: int = 0, log: Callable[[str], None] | None = None,
                 journal: Path | None = None):
        self.seeds = {sr.run.seed: sr for sr in seeds}
        self.retries = retries
        self.log = log or print
        self.journal = journal
        self.failures: list[Failure] = []
        self._tries: dict[Job, int] = {}

    def note(self, event: str, job: Job, where: str = "") -> None:
        """One line of the journal (OUT/jobs.log): when each job started and ended, and where it ran."""
        if self.journal is None:
            return
        import datetime

        stamp = datetime.datetime.now().isoformat(timespec="milliseconds")
        with open(self.journal, "a") as f:
            f.write(f"{stamp} {event} {job}{f' ({where})' if where else ''}\n")

    def ready(self) -> list[tuple[SeedRun, Job]]:
        return [(sr, job) for sr in self.seeds.values() for job in sr.ready()]

    def finish(self, sr: SeedRun, job: Job, outcome: tuple) -> Job | None:
        """Give a job's outcome to its seed; returns the job to run again when a retry is left."""
        self.note("done" if outcome[0] == "ok" else "failed", job)
        if outcome[0] == "ok":
            sr.done(job, outcome[1])
            return None
        _, error, bug = outcome
        self._tries[job] = self._tries.get(job, 0) + 1
        if self._tries[job] <= self.retries:
            self.log(f"{job} failed ({error.splitlines()[0]}); retry {self._tries[job]} of {self.retries}")
            return job
        skipped = [f"the rest of seed {sr.run.seed} (round {job.round} on)"]
        sr.fail(job, error)
        self.failures.append(Failure(job, error, log_path(sr.run, job), bug, skipped))
        where = log_path(sr.run, job)
        self.log(f"{job} failed: {error.splitlines()[0]}" + (f" (log: {where})" if where else "")
                 + f"; skipped: {', '.join(skipped)}")
        return None

    def run(self) -> list[Failure]:
        for sr in self.seeds.values():
            sr.start()
        self._run()
        return self.failures

    def _run(self) -> None:
        raise NotImplementedError


class InProcess(Scheduler):
    """One job at a time in this process (`--jobs 1`), seed after seed."""

    def _run(self) -> None:
        for sr in self.seeds.values():
            while not sr.finished:
                for job in sr.ready():
                    again: Job | None = job
                    while again is not None:
                        self.note("start", again, f"pid {os.getpid()}")
                        try:
                            outcome = ("ok", sr.work.do(again))
                        except SicError as e:
                            outcome = ("error", str(e), False)
                        again = self.finish(sr, again, outcome)
                    if sr.finished:
                        break


class LocalPool(Scheduler):
    """Up to `jobs` jobs at a time on as many spawned worker processes with `threads` torch threads each; a
    worker that dies fails its job alone and is replaced."""

    def __init__(self, seeds: list[SeedRun], jobs: int, threads: int, retries: int = 0,
                 log: Callable[[str], None] | None = None, journal: Path | None = None):
        super().__init__(seeds, retries, log, journal)
        self.jobs, self.threads = jobs, threads
        self.ctx = multiprocessing.get_context("spawn")
        self.idle: list[tuple] = []  # (process, conn)
        self.busy: dict[int, tuple] = {}  # result pipe's fileno -> (process, conn, seed run, job)

    def _worker(self) -> tuple:
        if self.idle:
            return self.idle.pop()
        parent, child = self.ctx.Pipe()
        p = self.ctx.Process(target=_worker, args=(child, self.threads), daemon=False)
        p.start()
        child.close()
        return p, parent

    def _start(self, sr: SeedRun, job: Job) -> None:
        p, conn = self._worker()
        self.note("start", job, f"worker pid {p.pid}")
        self.busy[conn.fileno()] = (p, conn, sr, job)  # known to stop() before the job is sent
        conn.send((sr.run, job))

    def stop(self) -> None:
        """SIGTERM every worker (a training checkpoints first) and wait for them."""
        workers = [(p, conn) for p, conn, *_ in self.busy.values()] + self.idle
        for p, _ in workers:
            if p.is_alive():
                p.terminate()
        for p, conn in workers:
            p.join(timeout=120)
            if p.is_alive():
                p.kill()
            conn.close()
        self.busy.clear()
        self.idle.clear()

    def _run(self) -> None:
        queue: list[tuple[SeedRun, Job]] = []
        # SIGTERM stops the workers as Ctrl-C does (each training checkpoints first) instead of ending this
        # process at once, which would leave its workers to their death signal and its pipes to the resource
        # tracker's warnings. The handler only takes note; the loop raises at its next turn (at least once a
        # second), where no worker is half registered.
        terminated: list[int] = []
        main = threading.current_thread() is threading.main_thread()
        previous = signal.signal(signal.SIGTERM, lambda signum, frame: terminated.append(signum)) if main else None
        try:
            while True:
                if terminated:
                    raise Terminated()
                queue += self.ready()
                while queue and len(self.busy) < self.jobs:
                    self._start(*queue.pop(0))
                if not self.busy:
                    break
                waiting = {w[1]: key for key, w in self.busy.items()} | {w[0].sentinel: key for key, w in self.busy.items()}
                for ready in wait(list(waiting), timeout=1.0):
                    key = waiting[ready]
                    if key not in self.busy:
                        continue  # its pipe and its sentinel were both ready
                    p, conn, sr, job = self.busy.pop(key)
                    outcome = None
                    try:
                        if conn.poll():
                            outcome = conn.recv()
                    except (EOFError, OSError):
                        outcome = None
                    if outcome is None:  # the worker died with the job
                        p.join(timeout=10)
                        conn.close()
                        how = ("was killed" if p.exitcode and p.exitcode < 0 else "was stopped (SIGTERM)"
                               if p.exitcode == 128 + signal.SIGTERM else f"exited with status {p.exitcode}")
                        outcome = ("error", f"its worker process {how} before it finished (out of memory?)", False)
                    else:
                        self.idle.append((p, conn))
                    again = self.finish(sr, job, outcome)
                    if again is not None:
                        queue.insert(0, (sr, again))
            for p, conn in self.idle:
                conn.send(None)
                p.join(timeout=30)
                conn.close()
            self.idle.clear()
        except BaseException:
            if main:  # a second Ctrl-C or SIGTERM must not cut the stop short
                signal.signal(signal.SIGINT, signal.SIG_IGN)
                signal.signal(signal.SIGTERM, signal.SIG_IGN)
            self.stop()
            raise
        finally:
            if previous is not None:
                signal.signal(signal.SIGTERM, previous)


class RayScheduler(Scheduler):
    """The jobs as Ray tasks, each reserving `threads` CPUs."""

    def __init__(self, seeds: list[SeedRun], threads: int, address: str | None = None, retries: int = 0,
                 log: Callable[[str], None] | None = None, jobs: int | None = None, journal: Path | None = None):
        super().__init__(seeds, retries, log, journal)
        self.threads, self.address, self.jobs = threads, address, jobs
        try:
            import ray
        except ImportError:
            raise JobsError("--backend ray needs Ray: pip install 'sicdsl[ray]'") from None
        self.ray = ray

    def _init(self) -> None:
        ray = self.ray
        if not ray.is_initialized():
            if self.address:  # an existing cluster: its resources are its own
                ray.init(address=self.address, log_to_driver=True, logging_level="ERROR")
            else:  # a local instance with the CPUs the jobs reserve
                ray.init(num_cpus=self.threads * (self.jobs or 1), include_dashboard=False, log_to_driver=True,
                         logging_level="ERROR")
        check_ray_versions(ray)

    def _run(self) -> None:
        ray = self.ray
        self._init()
        remote = ray.remote(num_cpus=self.threads, max_retries=0)(_ray_job)
        running: dict = {}
        queue: list[tuple[SeedRun, Job]] = []
        try:
            while True:
                queue += self.ready()
                while queue and (self.jobs is None or len(running) < self.jobs):
                    sr, job = queue.pop(0)
                    self.note("start", job, "ray")
                    running[remote.remote(sr.run, job, self.threads)] = (sr, job)
                if not running:
                    break
                done, _ = ray.wait(list(running), num_returns=1)
                for ref in done:
                    sr, job = running.pop(ref)
                    try:
                        outcome = ray.get(ref)
                    except Exception as e:  # noqa: BLE001 - a task whose worker died, or Ray's own failure
                        outcome = ("error", f"its Ray task failed: {type(e).__name__}: {str(e).splitlines()[0]}", False)
                    again = self.finish(sr, job, outcome)
                    if again is not None:
                        queue.insert(0, (sr, again))
        except BaseException:
            for ref in running:
                ray.cancel(ref)
            raise


def _ray_job(run: RunSpec, job: Job, threads: int) -> tuple:
    _library_log_to_train_logs()
    import torch

    torch.set_num_threads(threads)
    return _outcome(run, job)


def _versions() -> dict:
    from sicdsl.learning.skillset import versions

    return {k: v for k, v in versions().items() if k in ("sicdsl", "torch", "mujoco")}


def check_ray_versions(ray) -> None:
    """Refuse a cluster with a node whose sicdsl, torch or MuJoCo version is not the driver's."""
    from ray.util.scheduling_strategies import NodeAffinitySchedulingStrategy

    mine = _versions()
    probe = ray.remote(num_cpus=0)(_versions)
    nodes = [n for n in ray.nodes() if n.get("Alive")]
    refs = {n["NodeManagerAddress"]: probe.options(scheduling_strategy=NodeAffinitySchedulingStrategy(
        n["NodeID"], soft=False)).remote() for n in nodes}
    bad = []
    for where, ref in refs.items():
        theirs = ray.get(ref)
        diff = [f"{k} {theirs.get(k)} (driver {v})" for k, v in mine.items() if theirs.get(k) != v]
        if diff:
            bad.append(f"node {where}: {', '.join(diff)}")
    if bad:
        raise JobsError("Ray nodes with other versions than the driver's: " + "; ".join(bad)
                        + "; install the same versions on every node")


__all__ = ["Scheduler", "InProcess", "LocalPool", "RayScheduler", "Failure", "JobsError", "check_memory",
           "replay_bytes", "default_threads", "available_memory", "JOB_MEMORY_BASE"]
