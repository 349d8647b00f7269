"""Episodes of an evaluation spread over worker processes, with the results of the sequential run.

An episode depends only on its seed (the scene is drawn from it, the physics is reset, the planner is
deterministic), so episodes can run anywhere and in any order. The work is cut into chunks of consecutive
seeds of one skill set; each worker checks the spec once, compiles the task's scene once (one executor,
whose skills change with the chunk's set) and returns its chunk's results, which are put back in the order
the sequential run gives them. Workers are
started with `spawn` (no state inherited from the parent, no torch threads forked) and run torch on one
thread each, so N workers use N cores.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from sicdsl.chaining.executor import EpisodeResult, Executor
from sicdsl.errors import SicError

_WORKER: dict = {}


def _init(spec: str, task: str, executor_kw: dict) -> None:
    import signal

    from sicdsl.language.checker import check_spec

    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's to handle: it stops every worker
    _WORKER.update(checked=check_spec(spec), task=task, executor_kw=executor_kw, executor=None, sets={})


def _run_chunk(set_name: str, paths: dict[str, str], seeds: list[int]) -> tuple[str, list[EpisodeResult]]:
    from sicdsl.learning.skillset import load_skills

    checked, sets = _WORKER["checked"], _WORKER["sets"]
    if set_name not in sets:
        sets[set_name] = load_skills({op: Path(p) for op, p in paths.items()}, checked)
    if _WORKER["executor"] is None:  # one scene per worker, whatever set it runs
        _WORKER["executor"] = Executor(checked, _WORKER["task"], sets[set_name], **_WORKER["executor_kw"])
    ex = _WORKER["executor"]
    ex.use_skills(sets[set_name])
    return set_name, [ex.run(s) for s in seeds]


def chunks(seeds: list[int], jobs: int, per_job: int = 2) -> list[list[int]]:
    """`seeds` cut into at most `jobs * per_job` runs of consecutive seeds of near-equal length (several per
    worker, so that one slow chunk does not keep the others waiting)."""
    n = max(1, min(len(seeds), jobs * per_job))
    size, extra = divmod(len(seeds), n)
    out, start = [], 0
    for i in range(n):
        end = start + size + (i < extra)
        out.append(seeds[start:end])
        start = end
    return [c for c in out if c]


def _ready() -> bool:
    return True


def start_workers(spec: str | Path, task: str, executor_kw: dict, jobs: int) -> ProcessPoolExecutor:
    """`jobs` workers, started now: their start-up (importing torch and MuJoCo, checking the spec) overlaps
    whatever the caller does next, such as loading and checking the skill sets."""
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=multiprocessing.get_context("spawn"), initializer=_init,
                               initargs=(str(spec), task, executor_kw))
    for _ in range(jobs):
        pool.submit(_ready)
    return pool


def stop_workers(pool: ProcessPoolExecutor) -> None:
    """Cancel what is queued and end the workers now (Ctrl-C, or a chunk that failed): the others' results
    would be thrown away anyway."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # the executor offers no terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


def run_episodes(pool: ProcessPoolExecutor, sets: dict[str, dict[str, Path]], seeds: list[int], jobs: int,
                 on_episodes: Callable[[str, int], None] | None = None) -> dict[str, list[EpisodeResult]]:
    """{set name: results of `seeds`, in order} for each skill set (operator -> skill folder), run by the
    workers of `pool` (from `start_workers`, which it shuts down); `on_episodes(set name, n)` is called as
    chunks finish (a progress bar's update)."""
    work = [(name, {op: str(p) for op, p in paths.items()}, chunk)
            for name, paths in sets.items() for chunk in chunks(seeds, jobs)]
    done: dict[str, dict[int, EpisodeResult]] = {name: {} for name in sets}
    futures = {pool.submit(_run_chunk, *w): w for w in work}
    try:
        for future in as_completed(futures):
            try:
                name, results = future.result()
            except BrokenProcessPool:
                name, _, chunk = futures[future]
                raise SicError(f"a worker process died while running episodes {chunk[0]}-{chunk[-1]} of {name} (out of "
                               "memory?); run with --jobs 1 to see the failure") from None
            done[name].update({r.seed: r for r in results})
            if on_episodes is not None:
                on_episodes(name, len(results))
    except BaseException:
        stop_workers(pool)
        raise
    pool.shutdown(wait=True)
    return {name: [done[name][s] for s in seeds] for name in sets}


__all__ = ["chunks", "run_episodes", "start_workers", "stop_workers"]
