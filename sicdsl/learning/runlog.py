"""The run directory of one training and what it shows: lock, train.log, progress rows, plots.

- :class:`RunLock`: one training per directory, held with ``fcntl.flock`` on ``train.lock`` while it runs;
- :func:`trained_run_files`: what in a directory is a trained run, which a fresh start must not replace
  unless asked to;
- :class:`RunLog`: ``train.log`` (and the ``sicdsl.learning`` logger), progress rows (``progress.csv``
  and TensorBoard scalars under ``tb/``), the tqdm bar, ``learning_curve.png`` and ``summary.json``.
"""

from __future__ import annotations

import contextlib
import csv
import json
import logging
import os
import pathlib
import time
import weakref
from typing import Any

from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write

from .checkpoint import CHECKPOINT_NAME, POLICY_NAME, REPLAY_GLOB, SEGMENT_DIR

__all__ = ["CSV_FIELDS", "RunError", "RunLock", "RunLog", "claim_run_dir", "first_success_at",
           "trained_run_files"]

CSV_FIELDS = ("env_steps", "episodes", "updates", "eval_success", "train_success", "critic_loss", "actor_loss", "wall_s")
LOCK_NAME = "train.lock"
SUMMARY_NAME = "summary.json"
CURVE_NAME = "learning_curve.png"


class RunError(SicError):
    """A training cannot run as asked: its directory is in use or holds a run it would replace, or bad arguments."""


def trained_run_files(out_dir: pathlib.Path) -> list[pathlib.Path]:
    """The files in ``out_dir`` that hold training results (checkpoint, replay, policy, summary)."""
    out_dir = pathlib.Path(out_dir)
    found = [out_dir / n for n in (CHECKPOINT_NAME, POLICY_NAME, SUMMARY_NAME) if (out_dir / n).exists()]
    found += sorted(out_dir.glob(REPLAY_GLOB))
    seg_dir = out_dir / SEGMENT_DIR
    if seg_dir.is_dir():
        found += sorted(seg_dir.glob("*.npz"))
    return found


def claim_run_dir(out_dir: pathlib.Path, resume: bool, overwrite: bool, has_checkpoint: bool) -> bool:
    """Whether the training resumes; a fresh start that would replace a trained run is refused unless
    ``overwrite`` (nothing trained is lost by mistake)."""
    if resume and has_checkpoint:
        return True
    trained = trained_run_files(out_dir)
    if trained and not overwrite:
        if resume:
            raise RunError(f"{out_dir} holds a trained run ({trained[0].name}) but no checkpoint to resume; "
                           "pass --overwrite to train it again from scratch")
        raise RunError(f"{out_dir} holds a trained run; pass --resume to continue it or --overwrite to replace it")
    return False


def first_success_at(eval_history: list[dict], level: float = 0.8) -> int | None:
    """env_steps of the first evaluation with success >= ``level`` (t80 for 0.8)."""
    for rec in eval_history:
        if rec["success"] >= level:
            return int(rec["env_steps"])
    return None


class RunLock:
    """An exclusive ``flock`` on ``out_dir/train.lock`` that holds the pid of its owner; released by :meth:`release`
    (and by the kernel when the process dies, so a killed run leaves no stale lock)."""

    def __init__(self, out_dir: pathlib.Path):
        import fcntl

        self.path = pathlib.Path(out_dir) / LOCK_NAME
        while True:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                pid = os.read(fd, 32).decode(errors="replace").strip() or "unknown"
                os.close(fd)
                raise RunError(f"{out_dir} is in use by another training (pid {pid}); wait for it to finish or "
                               "stop it, or train into another directory") from None
            # The holder before us may have removed the file after we opened it: lock the file that is there.
            try:
                same = os.stat(self.path).st_ino == os.fstat(fd).st_ino
            except FileNotFoundError:
                same = False
            if same:
                break
            os.close(fd)
        os.ftruncate(fd, 0)
        os.write(fd, f"{os.getpid()}\n".encode())
        # Released by release(), else when the object is collected or the interpreter exits.
        self._finalizer = weakref.finalize(self, _unlock, fd, self.path, os.getpid())

    def release(self) -> None:
        self._finalizer()


def _unlock(fd: int, path: pathlib.Path, owner: int) -> None:
    if os.getpid() == owner:  # not from a forked child that inherited the lock
        with contextlib.suppress(OSError):
            path.unlink()
    os.close(fd)


class RunLog:
    """What a training writes for people: ``train.log``, progress rows, TensorBoard scalars, bar, plot, summary.

    A resumed run writes nothing until :meth:`begin` (the trainer calls it when there is training left):
    until then log lines are kept in memory, and a resume with nothing to do leaves every file as it was.
    """

    def __init__(self, out_dir: pathlib.Path, name: str, progress: bool):
        self.out_dir, self.name, self.progress = pathlib.Path(out_dir), name, progress
        self.csv_path = self.out_dir / "progress.csv"
        self.log_path = self.out_dir / "train.log"
        self.rows: list[dict] = []
        self.since_row = {"closs": 0.0, "aloss": 0.0, "n": 0}
        self._file = None
        self._pending: list[str] = []
        self._writer = None
        self._resumed = False
        self._wall_before = 0.0
        self._t_start = time.perf_counter()

    # ---------------------------------------------------------------- train.log
    def log(self, msg: str, level: int = logging.INFO) -> None:
        logging.getLogger("sicdsl.learning").log(level, msg)
        line = f"{time.strftime('%Y-%m-%d %H:%M:%S')} {msg}\n"
        if self._file is not None:
            self._file.write(line)
        else:
            self._pending.append(line)

    def _open_log(self) -> None:
        if self._file is None:
            self._file = open(self.log_path, "a", buffering=1)
            self._file.writelines(self._pending)
            self._pending = []

    # ---------------------------------------------------------------- lifecycle
    def start_fresh(self) -> None:
        """A new run: remove the previous run's outputs, write the CSV header, start train.log."""
        for p in [self.out_dir / SUMMARY_NAME, self.out_dir / CURVE_NAME,
                  *(self.out_dir / "tb").glob("events.out.tfevents.*")]:
            p.unlink(missing_ok=True)
        self._write_csv()
        self._open_log()

    def restore(self, rows: list[dict], since_row: dict, wall_s: float) -> None:
        """A resumed run: the checkpoint's rows, loss sums since the last row and wall-clock."""
        self.rows = [dict(r) for r in rows]
        self.since_row = dict(since_row)
        self._wall_before, self._t_start = float(wall_s), time.perf_counter()
        self._resumed = True

    def begin(self, env_steps: int) -> None:
        """Training is about to run: start train.log, and for a resumed run drop the rows an interrupted run
        logged after its checkpoint (CSV rewritten; TensorBoard purges events from ``env_steps`` on)."""
        self._open_log()
        if self._resumed:
            self._write_csv()
            self._resumed = False
        if self._writer is None:
            from torch.utils.tensorboard import SummaryWriter

            self._writer = SummaryWriter(str(self.out_dir / "tb"), purge_step=env_steps or None)

    def state_dict(self) -> dict:
        return {"csv_rows": [dict(r) for r in self.rows], "since_row": dict(self.since_row)}

    @property
    def wall_s(self) -> float:
        """Training wall-clock in seconds, summed over the sessions of a resumed run."""
        return self._wall_before + (time.perf_counter() - self._t_start)

    # ---------------------------------------------------------------- progress rows
    def add_losses(self, critic_loss: float, actor_loss: float, n_updates: int) -> None:
        acc = self.since_row
        acc["closs"] += critic_loss * n_updates
        acc["aloss"] += actor_loss * n_updates
        acc["n"] += n_updates

    def add_row(self, env_steps: int, episodes: int, updates: int, eval_success: float, train_success: float,
                wall_s: float) -> dict:
        """A progress row: the counters, success rates and mean losses since the previous row."""
        acc = self.since_row
        n = acc["n"]
        row = {"env_steps": env_steps, "episodes": episodes, "updates": updates,
               "eval_success": eval_success, "train_success": train_success,
               "critic_loss": acc["closs"] / n if n else float("nan"),
               "actor_loss": acc["aloss"] / n if n else float("nan"), "wall_s": round(wall_s, 3)}
        self.since_row = {"closs": 0.0, "aloss": 0.0, "n": 0}
        self.rows.append(row)
        with open(self.csv_path, "a", newline="") as f:
            csv.DictWriter(f, CSV_FIELDS).writerow(row)
        if self._writer is not None:
            for key in ("eval_success", "train_success", "critic_loss", "actor_loss"):
                self._writer.add_scalar(f"{self.name}/{key}", row[key], env_steps)
            self._writer.add_scalar(f"{self.name}/updates", updates, env_steps)
        return row

    def _write_csv(self) -> None:
        with open(self.csv_path, "w", newline="") as f:
            w = csv.DictWriter(f, CSV_FIELDS)
            w.writeheader()
            w.writerows(self.rows)

    def progress_bar(self, total: int, initial: int):
        from tqdm.auto import tqdm

        return tqdm(total=total, initial=min(initial, total), desc=self.name, unit="step",
                    disable=not self.progress, dynamic_ncols=True, smoothing=0.05)

    def flush(self) -> None:
        if self._writer is not None:
            self._writer.flush()

    # ---------------------------------------------------------------- end of training
    def plot(self, t80: int | None) -> None:
        """learning_curve.png: evaluation and training success over env steps, t80 marked."""
        from matplotlib.backends.backend_agg import FigureCanvasAgg
        from matplotlib.figure import Figure

        fig = Figure(figsize=(6, 4), dpi=100)
        FigureCanvasAgg(fig)
        ax = fig.add_subplot(1, 1, 1)
        if self.rows:
            steps = [r["env_steps"] for r in self.rows]
            ax.plot(steps, [r["eval_success"] for r in self.rows], marker="o", label="eval success (deterministic)")
            ax.plot(steps, [r["train_success"] for r in self.rows], alpha=0.6, label="train success (exploring)")
        if t80 is not None:
            ax.axvline(t80, color="gray", linestyle="--", label=f"t80 = {t80}")
        ax.set_xlabel("environment steps")
        ax.set_ylabel("success rate")
        ax.set_ylim(-0.02, 1.02)
        ax.set_title(self.name)
        ax.grid(alpha=0.3)
        ax.legend(loc="lower right")
        fig.tight_layout()
        atomic_write(self.out_dir / CURVE_NAME, lambda f: fig.savefig(f, format="png"))

    def summary(self, counters: dict[str, int], eval_history: list[dict], train_success: float,
                paths: dict[str, pathlib.Path]) -> dict[str, Any]:
        """What summary.json holds: counters, final/best success, t80, wall-clock, the evaluations, file paths."""
        return {"name": self.name, **counters,
                "final_success": eval_history[-1]["success"] if eval_history else None,
                "best_success": max((r["success"] for r in eval_history), default=None),
                "t80": first_success_at(eval_history), "wall_s": self.wall_s, "train_success": train_success,
                "eval_history": [dict(r) for r in eval_history], **{k: str(v) for k, v in paths.items()}}

    def write_summary(self, summary: dict[str, Any]) -> None:
        text = json.dumps(summary, indent=2, default=str)
        atomic_write(self.out_dir / SUMMARY_NAME, lambda f: f.write(text.encode()))

    def has_summary(self) -> bool:
        return (self.out_dir / SUMMARY_NAME).exists()

    def close(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._file is not None:
            self._file.close()
            self._file = None
        self._pending = []
