"""Checkpoint files of a training run: what is written, when, and how it is read back.

A run directory holds

- ``checkpoint.pt``: everything needed to continue the run exactly (weights, optimisers, normalisers,
  RNG states, counters, progress rows), read back with ``torch.load(..., weights_only=True)``, so it may
  hold only tensors and primitive containers; it names the replay index of the same moment;
- ``replay_<env_steps>.npz``: the replay index, a small file saying which episodes the buffer held and in
  which segments they are;
- ``replay/<first>-<end>.npz``: append-only segments, each the episodes stored between two checkpoints,
  so a checkpoint writes only what was added since the one before;
- ``policy.pt``: the deterministic actor and its normalisers (``Policy.load``), rewritten with each checkpoint.

Every file is written with :func:`sicdsl.fileio.atomic_write`, and in the order segment, index,
``checkpoint.pt``, policy: the rename of ``checkpoint.pt`` commits a checkpoint, and files the previous
checkpoint needs are removed only after it, so a kill at any moment (even ``kill -9``) or a full disk
leaves a complete checkpoint behind.  :func:`load_arrays` reads a replay index back as the arrays it
indexes, so code that reads ``state["replay_file"]`` sees the whole buffer whichever layout wrote it.

:class:`CheckpointSchedule` says when to checkpoint (by env steps and by wall-clock), and
:class:`StopSignals` defers SIGINT/SIGTERM until the trainer has written a checkpoint.
"""

from __future__ import annotations

import contextlib
import errno
import os
import pathlib
import signal
import threading
import time
from typing import Any, Callable, Mapping

import numpy as np

from sicdsl.errors import SicError
from sicdsl.fileio import atomic_write
from sicdsl.learning.schedule import ALGORITHMS

__all__ = [
    "CheckpointError",
    "METADATA_KEYS",
    "CHECKPOINT_FORMAT",
    "POLICY_FORMAT",
    "atomic_write",
    "save_torch",
    "load_torch",
    "save_arrays",
    "load_arrays",
    "check_metadata",
    "check_resumable",
    "resume_keys",
    "plain",
    "Checkpointer",
    "CheckpointSchedule",
    "StopSignals",
]

CHECKPOINT_FORMAT = "sicdsl.ddpg_her.checkpoint/1"
POLICY_FORMAT = "sicdsl.ddpg_her.policy/1"
REPLAY_INDEX_FORMAT = "sicdsl.ddpg_her.replay-index/2"
#: The index of runs from before episodes could differ in length: its segments hold no lengths (all T steps).
REPLAY_INDEX_FORMAT_FIXED_LENGTH = "sicdsl.ddpg_her.replay-index/1"

CHECKPOINT_NAME = "checkpoint.pt"
POLICY_NAME = "policy.pt"
SEGMENT_DIR = "replay"
REPLAY_GLOB = "replay_*.npz"

#: Metadata fields that must agree between a checkpoint and the run resuming it.
METADATA_KEYS = ("spec_hash", "operator", "signature", "obs_dim", "goal_dim")
#: Dimensions of the networks and the replay buffer, which a checkpoint must match.
DIM_KEYS = ("obs_dim", "goal_dim", "act_dim", "episode_length")
#: Config fields a run cannot change when it resumes (they shape the networks or the buffer).
FIXED_CONFIG_KEYS = ("hidden_sizes", "buffer_size", "n_critics")
#: The value of a field in checkpoints written before the field existed, fixed or changeable: a resume compares
#: it like a saved one (a fixed field refuses another value; a changeable one names the change).
#: `target_cycle_steps` 0: baselines' once per rollout batch.
CONFIG_PREDATES = {"n_critics": 1, "target_cycle_steps": 0, "stage_episodes": "task"}


class CheckpointError(SicError, RuntimeError):
    """A checkpoint cannot be used or written: it is corrupt, truncated, from another run, or the disk is full."""


# ----------------------------------------------------------------------------------------------
# Files
# ----------------------------------------------------------------------------------------------
def _unreadable(path: pathlib.Path, what: str) -> CheckpointError:
    """One sentence naming the file and what is wrong with it, without the reading library's text."""
    try:
        empty = path.stat().st_size == 0
    except OSError:
        empty = False
    state = "empty" if empty else "corrupt or truncated"
    return CheckpointError(f"{what} {path} is {state}, not a complete sicdsl {what}; delete it or retrain")


def save_torch(obj: Any, path: str | os.PathLike) -> pathlib.Path:
    """Atomically ``torch.save`` ``obj`` to ``path``.

    Serialised in memory first: torch reports a failed file write (a full disk) as a RuntimeError
    without its errno, while a plain write raises the OSError the caller can tell apart.
    """
    import io

    import torch

    data = io.BytesIO()
    torch.save(obj, data)
    return atomic_write(path, lambda f: f.write(data.getbuffer()))


def load_torch(path: str | os.PathLike, what: str = "checkpoint") -> Any:
    """``torch.load(path, weights_only=True)``; a file that cannot be read becomes :class:`CheckpointError`.

    ``what`` names the kind of file in the message ("checkpoint", "policy file").
    """
    import torch

    path = pathlib.Path(path)
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except (FileNotFoundError, PermissionError, IsADirectoryError, NotADirectoryError):
        raise  # what is wrong is the path, and the OSError's message says so
    except Exception:  # unpickling / zip errors of every kind: their text is no help to the user
        raise _unreadable(path, what) from None


def save_arrays(path: str | os.PathLike, arrays: Mapping[str, np.ndarray]) -> pathlib.Path:
    """Atomically write ``arrays`` as an uncompressed ``.npz`` (fast for large replay buffers)."""
    return atomic_write(path, lambda f: np.savez(f, **arrays))


def _read_npz(path: pathlib.Path, what: str) -> dict[str, np.ndarray]:
    try:
        with np.load(path, allow_pickle=False) as data:
            if not hasattr(data, "files"):
                raise ValueError("not an npz archive")
            return {k: data[k] for k in data.files}
    except FileNotFoundError:
        raise
    except Exception:  # BadZipFile, pickled objects, truncated members, zlib errors...
        raise _unreadable(path, what) from None


def load_arrays(path: str | os.PathLike) -> dict[str, np.ndarray]:
    """Every array of an ``.npz`` file; a file that cannot be read becomes :class:`CheckpointError`.

    A replay index (written by :class:`Checkpointer`) reads back as the replay arrays it indexes,
    reassembled from its segments: ``o``, ``ag``, ``g``, ``a`` in storage order, ``ptr``,
    ``n_stored``, ``n_added`` and ``env_steps``, as a whole-buffer file holds them.
    """
    path = pathlib.Path(path)
    arrays = _read_npz(path, "checkpoint file")
    if "index_format" in arrays:
        return _ReplayIndex.from_arrays(path, arrays).assemble()
    return arrays


def plain(obj):
    """numpy RNG state (or any nesting of it) -> plain Python ints/strs/dicts, which weights-only loading accepts."""
    if isinstance(obj, dict):
        return {str(k): plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [plain(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.integer):
        return int(obj)
    return obj


# ----------------------------------------------------------------------------------------------
# Compatibility of a checkpoint with the run resuming it
# ----------------------------------------------------------------------------------------------
def resume_keys(saved: Mapping[str, Any], current: Mapping[str, Any], keys=METADATA_KEYS) -> tuple[str, ...]:
    """`keys`, with the skill hash standing in for the spec hash where both sides have one: a spec edit
    that leaves this skill's MDP alone does not stop its run from resuming (older checkpoints have none)."""
    if saved.get("skill_hash") is not None and current.get("skill_hash") is not None:
        # a run recorded with the previous definition of the skill hash is compared under that definition
        same = saved.get("skill_format") == current.get("skill_format") or "legacy_skill_hash" not in current
        key = "skill_hash" if same else "legacy_skill_hash"
        return tuple(key if k == "spec_hash" else k for k in keys)
    return tuple(keys)


def _with_legacy_hash(saved: Mapping[str, Any]) -> Mapping[str, Any]:
    """A checkpoint's metadata; one written before skill hashes had a format holds the legacy hash."""
    if "skill_format" not in saved and saved.get("skill_hash") is not None:
        return {**saved, "legacy_skill_hash": saved["skill_hash"]}
    return saved


def check_metadata(
    saved: Mapping[str, Any], current: Mapping[str, Any], path: str | os.PathLike, keys=METADATA_KEYS
) -> None:
    """Raise :class:`CheckpointError` naming the first of ``keys`` whose values differ.

    A key absent from one side counts as ``None``, so it differs from any present value.
    """
    for key in keys:
        old, new = saved.get(key), current.get(key)
        if key == "skill_hash" and old != new and saved.get("skill_content") and current.get("skill_content"):
            from sicdsl.learning.identity import first_difference

            why = first_difference(saved["skill_content"], current["skill_content"]) or "its content"
            raise CheckpointError(f"checkpoint {path} was trained for another skill ({why}); delete the checkpoint "
                                  "or train into another directory")
        if _normalise(old) != _normalise(new):
            raise CheckpointError(
                f"checkpoint {path} does not match this run: field {key!r} is {old!r} in the checkpoint "
                f"but {new!r} now (delete the checkpoint or run without resume to start fresh)"
            )


def check_resumable(state: Mapping[str, Any], path: str | os.PathLike, metadata: Mapping[str, Any],
                    dims: Mapping[str, Any], config: Mapping[str, Any]) -> list[str]:
    """Raise :class:`CheckpointError` unless the checkpoint ``state`` fits this run; return the config fields
    that changed (allowed: the resumed run continues with the new values)."""
    parts = {k: state.get(k, {}) for k in ("metadata", "dims", "config")}
    for k, v in parts.items():
        if not isinstance(v, Mapping):
            raise CheckpointError(f"checkpoint {path} is corrupt (its {k} is not a mapping); delete it or retrain")
    saved_meta, old_cfg = _with_legacy_hash(parts["metadata"]), parts["config"]
    check_metadata(saved_meta, metadata, path, resume_keys(saved_meta, metadata))
    check_metadata(parts["dims"], dims, path, DIM_KEYS)
    saved_cfg, asked = {**CONFIG_PREDATES, **old_cfg}, {**CONFIG_PREDATES, **config}
    for key in FIXED_CONFIG_KEYS:
        old, new = _normalise(saved_cfg.get(key)), _normalise(asked.get(key))
        if old != new:
            setting = f"{key}=" + (",".join(str(v) for v in old) if isinstance(old, list) else str(old))
            named = [name for name, overrides in ALGORITHMS.items() if overrides == (setting,)]
            fits = f"--algorithm {named[0]}" if named else f"--config {setting}"
            raise CheckpointError(f"checkpoint {path} was trained with {key} = {old}, but this run asks for {new}: "
                                  f"a resumed run keeps its networks and replay buffer; resume with {fits}, or "
                                  "train afresh into another directory")
    return [f"{k}: {saved_cfg[k]!r} -> {config[k]!r}" for k in config
            if k in saved_cfg and _normalise(saved_cfg[k]) != _normalise(config[k])]


def _normalise(value: Any) -> Any:
    # Tuples and lists compare equal (a tuple saved by torch may come back as a tuple, JSON gives lists).
    if isinstance(value, (list, tuple)):
        return [_normalise(v) for v in value]
    if isinstance(value, dict):
        return {k: _normalise(v) for k, v in value.items()}
    return value


# ----------------------------------------------------------------------------------------------
# The replay buffer on disk: append-only segments and an index
# ----------------------------------------------------------------------------------------------
class _ReplayIndex:
    """Which episodes a replay buffer held at one checkpoint, and the segments that hold them.

    Episodes are numbered in the order they were stored (``0 .. n_added - 1``); episode ``k`` sits in
    ring slot ``k % capacity``, and the buffer holds the last ``n_stored`` of them.  ``segments`` are
    ``(file name, first episode, episode count)``, contiguous and in order, covering at least the held
    episodes (a segment's episodes before the held range were overwritten and are skipped).
    """

    def __init__(self, path: pathlib.Path, segments: list[tuple[str, int, int]], n_added: int, n_stored: int,
                 ptr: int, capacity: int, env_steps: int, dims: tuple[int, int, int, int], lengths_kept: bool = True):
        self.path, self.directory, self.segments = path, path.parent / SEGMENT_DIR, list(segments)
        self.n_added, self.n_stored, self.ptr, self.capacity = int(n_added), int(n_stored), int(ptr), int(capacity)
        self.env_steps, self.dims = int(env_steps), tuple(int(d) for d in dims)
        self.lengths_kept = lengths_kept
        """Whether every segment must hold its episodes' lengths (an index of the older format: each T steps unless
        its segments hold them)."""

    def arrays(self) -> dict[str, np.ndarray]:
        return {"index_format": np.array(REPLAY_INDEX_FORMAT),
                "segment_files": np.array([s[0] for s in self.segments], dtype=str),
                "segment_first": np.array([s[1] for s in self.segments], np.int64),
                "segment_count": np.array([s[2] for s in self.segments], np.int64),
                "n_added": np.array(self.n_added, np.int64), "n_stored": np.array(self.n_stored, np.int64),
                "ptr": np.array(self.ptr, np.int64), "capacity": np.array(self.capacity, np.int64),
                "env_steps": np.array(self.env_steps, np.int64), "dims": np.array(self.dims, np.int64)}

    @classmethod
    def from_arrays(cls, path: pathlib.Path, arrays: Mapping[str, np.ndarray]) -> "_ReplayIndex":
        try:
            fmt = str(arrays["index_format"])
            if fmt not in (REPLAY_INDEX_FORMAT, REPLAY_INDEX_FORMAT_FIXED_LENGTH):
                raise ValueError
            segments = [(str(f), int(s), int(c)) for f, s, c in
                        zip(arrays["segment_files"], arrays["segment_first"], arrays["segment_count"], strict=True)]
            index = cls(path, segments, arrays["n_added"], arrays["n_stored"], arrays["ptr"],
                        arrays["capacity"], arrays["env_steps"], tuple(arrays["dims"]), fmt == REPLAY_INDEX_FORMAT)
            if len(index.dims) != 4 or index.capacity < 1:
                raise ValueError
        except (KeyError, ValueError, TypeError):
            raise _unreadable(path, "checkpoint file") from None
        return index

    def assemble(self) -> dict[str, np.ndarray]:
        """The held episodes in storage order (slot order), as ``HerReplayBuffer.state_arrays`` gives them."""
        path = self.path
        T, od, gd, ad = self.dims
        n, cap, E = self.n_stored, self.capacity, self.n_added
        if n != min(E, cap) or self.ptr != E % cap:
            raise CheckpointError(f"checkpoint file {path} is corrupt or truncated: its counts do not agree; "
                                  "delete it or retrain")
        out = {"o": np.zeros((n, T + 1, od), np.float32), "ag": np.zeros((n, T + 1, gd), np.float32),
               "g": np.zeros((n, T, gd), np.float32), "a": np.zeros((n, T, ad), np.float32),
               "length": np.full(n, T, np.int64)}
        live_from = E - n
        covered = live_from
        for name, first, count in self.segments:
            seg_path = self.directory / name
            if first > covered or count < 1:
                raise CheckpointError(f"checkpoint file {path} is corrupt or truncated: its segments leave a gap "
                                      f"at episode {covered}; delete it or retrain")
            try:
                seg = _read_npz(seg_path, "checkpoint file")
            except FileNotFoundError:
                raise CheckpointError(f"checkpoint file {seg_path} is missing (the replay index {path} names it); "
                                      "the run cannot be resumed: retrain") from None
            lo = max(first, live_from)
            hi = min(first + count, E)
            if hi <= lo:
                continue
            slots = np.arange(lo, hi) % cap
            for key, shape in (("o", (T + 1, od)), ("ag", (T + 1, gd)), ("g", (T, gd)), ("a", (T, ad))):
                src = seg.get(key)
                if src is None or src.shape != (count,) + shape:
                    raise _unreadable(seg_path, "checkpoint file")
                out[key][slots] = src[lo - first:hi - first]
            length = seg.get("length")  # required by the index's format; else (an older run) all T unless given
            if length is not None or self.lengths_kept:
                if length is None or length.shape != (count,) or ((length < 1) | (length > T)).any():
                    raise _unreadable(seg_path, "checkpoint file")
                out["length"][slots] = length[lo - first:hi - first]
            covered = max(covered, hi)
        if covered != E:
            raise CheckpointError(f"checkpoint file {path} is corrupt or truncated: its segments end at episode "
                                  f"{covered}, not {E}; delete it or retrain")
        out.update(ptr=np.array(self.ptr, np.int64), n_stored=np.array(n, np.int64),
                   n_added=np.array(E, np.int64), env_steps=np.array(self.env_steps, np.int64))
        return out


class _ReplayWriter:
    """Writes the replay buffer as append-only segments plus an index (see :class:`_ReplayIndex`).

    ``segments`` and ``saved_upto`` describe the last committed checkpoint: its segments hold every
    held episode below ``saved_upto``, so the next checkpoint writes only episodes ``saved_upto ..``.
    """

    def __init__(self, out_dir: pathlib.Path):
        self.out_dir, self.directory = out_dir, out_dir / SEGMENT_DIR
        self.segments: list[tuple[str, int, int]] = []
        self.saved_upto = 0
        self.index_name: str | None = None  # the committed checkpoint's replay file, never overwritten

    def adopt(self, name: str, index: _ReplayIndex | None) -> None:
        """After a restore from replay file ``name``: its segments (none when it holds the whole buffer)."""
        self.index_name = name
        if index is not None:
            self.segments, self.saved_upto = list(index.segments), index.n_added
        else:
            self.segments, self.saved_upto = [], -1  # nothing on disk as segments yet: the next checkpoint writes all

    def write(self, buffer, env_steps: int, written: list[pathlib.Path]) -> tuple[str, list, int]:
        """Write the new segment (if any) and the index; return (index name, segments, saved_upto) to commit."""
        E, n, cap = int(buffer.n_added), int(buffer.n_stored), int(buffer.capacity)
        live_from = E - n
        segments = [s for s in self.segments if s[1] + s[2] > live_from]
        start = max(self.saved_upto, live_from)
        if E > start:
            slots = np.arange(start, E) % cap
            name = f"{start:012d}-{E:012d}.npz"
            seg = {"o": buffer.o[slots], "ag": buffer.ag[slots], "g": buffer.g[slots], "a": buffer.a[slots],
                   "length": buffer.length[slots]}
            self.directory.mkdir(exist_ok=True)
            written.append(self.directory / name)
            save_arrays(self.directory / name, seg)
            segments.append((name, start, E - start))
        index_name = f"replay_{env_steps:012d}.npz"
        if index_name == self.index_name:
            if E == self.saved_upto:  # nothing stored since: the committed index says it all
                return index_name, segments, E
            index_name = f"replay_{env_steps:012d}_{E:012d}.npz"
        T = int(buffer.T)
        od, gd, ad = buffer.dims
        index = _ReplayIndex(self.out_dir / index_name, segments, E, n, buffer.ptr, cap, env_steps, (T, od, gd, ad))
        written.append(self.out_dir / index_name)
        save_arrays(self.out_dir / index_name, index.arrays())
        return index_name, segments, E

    def commit(self, index_name: str, segments: list, saved_upto: int) -> None:
        self.index_name, self.segments, self.saved_upto = index_name, segments, saved_upto

    def remove_unreferenced(self) -> None:
        keep = {s[0] for s in self.segments}
        if self.directory.is_dir():
            for p in self.directory.iterdir():
                if p.name not in keep:
                    p.unlink(missing_ok=True)


# ----------------------------------------------------------------------------------------------
# Checkpointer: the files of one run directory
# ----------------------------------------------------------------------------------------------
def _disk_error(exc: OSError, out_dir: pathlib.Path) -> CheckpointError:
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        cause = "no space left on the device" if exc.errno == errno.ENOSPC else "the disk quota is exceeded"
    else:
        cause = (exc.strerror or type(exc).__name__).lower()
    return CheckpointError(f"could not write a checkpoint in {out_dir}: {cause}; the last complete checkpoint "
                           "is kept (make room, then continue with --resume)")


class Checkpointer:
    """Writes and reads the checkpoint files of the run directory ``out_dir`` (see the module docstring)."""

    def __init__(self, out_dir: str | os.PathLike):
        self.out_dir = pathlib.Path(out_dir)
        self.ckpt_path = self.out_dir / CHECKPOINT_NAME
        self.policy_path = self.out_dir / POLICY_NAME
        self._replay = _ReplayWriter(self.out_dir)

    def exists(self) -> bool:
        return self.ckpt_path.exists()

    def replay_files(self) -> list[pathlib.Path]:
        seg_dir = self.out_dir / SEGMENT_DIR
        segs = sorted(seg_dir.glob("*.npz")) if seg_dir.is_dir() else []
        return sorted(self.out_dir.glob(REPLAY_GLOB)) + segs

    def save(self, state: Mapping[str, Any], buffer, policy_state: Mapping[str, Any]) -> pathlib.Path:
        """Commit a checkpoint: the replay segment and index, ``policy.pt``, then ``checkpoint.pt``.

        The policy goes first: a run killed between the two resumes from the previous checkpoint and writes
        the policy again, whereas a policy written last could stay one checkpoint behind a run that a resume
        then finds finished.

        ``state`` is the trainer's state (see ``Trainer.state_dict``), ``buffer`` the replay buffer.
        A failure to write (a full disk) raises :class:`CheckpointError` and keeps the previous checkpoint.
        """
        env_steps = int(state["counters"]["env_steps"])
        written: list[pathlib.Path] = []
        committed = False
        try:
            index_name, segments, saved_upto = self._replay.write(buffer, env_steps, written)
            full = dict(state, format=CHECKPOINT_FORMAT, replay_file=index_name, replay_episodes=int(buffer.n_stored))
            save_torch(policy_state, self.policy_path)
            save_torch(full, self.ckpt_path)
            committed = True
            self._replay.commit(index_name, segments, saved_upto)
        except OSError as exc:
            if not committed:
                for p in written:
                    with contextlib.suppress(OSError):
                        p.unlink()
            raise _disk_error(exc, self.out_dir) from exc
        for p in self.out_dir.glob(REPLAY_GLOB):
            if p.name != index_name:
                p.unlink(missing_ok=True)
        self._replay.remove_unreferenced()
        return self.ckpt_path

    def load(self, metadata: Mapping[str, Any], dims: Mapping[str, Any],
             config: Mapping[str, Any]) -> tuple[dict, dict[str, np.ndarray], list[str]]:
        """Read ``checkpoint.pt`` and its replay buffer, checked against this run.

        Returns ``(state, replay arrays, changed config fields)``; raises :class:`CheckpointError`.
        """
        path = self.ckpt_path
        state = load_torch(path)
        if not isinstance(state, dict) or state.get("format") != CHECKPOINT_FORMAT:
            raise CheckpointError(f"checkpoint {path} is corrupt or truncated, or not a sicdsl DDPG+HER checkpoint; "
                                  "delete it or retrain")
        changed = check_resumable(state, path, metadata, dims, config)
        replay_path = self.out_dir / str(state.get("replay_file"))
        if "replay_file" not in state or not replay_path.exists():
            raise CheckpointError(f"checkpoint {path} is corrupt or truncated: its replay buffer {replay_path} is "
                                  "missing; delete it or retrain")
        raw = _read_npz(replay_path, "checkpoint file")
        index = _ReplayIndex.from_arrays(replay_path, raw) if "index_format" in raw else None
        arrays = index.assemble() if index is not None else raw
        try:
            if int(arrays["env_steps"]) != int(state["counters"]["env_steps"]):
                raise ValueError
        except (KeyError, ValueError, TypeError):
            raise CheckpointError(f"checkpoint {path} is corrupt or truncated: its replay buffer {replay_path} was "
                                  "written at another step; delete it or retrain") from None
        self._replay.adopt(replay_path.name, index)
        return state, arrays, changed

    def remove(self) -> None:
        """Delete checkpoint.pt, the replay files and policy.pt."""
        for p in [self.ckpt_path, self.policy_path, *self.replay_files()]:
            p.unlink(missing_ok=True)
        with contextlib.suppress(OSError):
            (self.out_dir / SEGMENT_DIR).rmdir()
        self._replay = _ReplayWriter(self.out_dir)

    def remove_temporaries(self) -> None:
        """Delete temporary files that a write cut short by ``kill -9`` left (``atomic_write``'s ``.NAME.*.tmp``)."""
        for d in (self.out_dir, self.out_dir / SEGMENT_DIR):
            if d.is_dir():
                for p in d.glob(".*.tmp"):
                    p.unlink(missing_ok=True)


# ----------------------------------------------------------------------------------------------
# When to checkpoint, and stopping on a signal
# ----------------------------------------------------------------------------------------------
class CheckpointSchedule:
    """Checkpoints at every multiple of ``every_steps`` env steps and after ``every_seconds`` of wall-clock.

    Checked at episode boundaries: a time checkpoint is due when the next boundary (one more batch of
    ``batch_s`` seconds) would end past ``every_seconds`` since the last checkpoint, so a kill loses about
    ``every_seconds`` of training at most.  0 turns either off.
    """

    def __init__(self, every_steps: int, every_seconds: float, env_steps: int,
                 clock: Callable[[], float] = time.monotonic):
        self.every_steps, self.every_seconds, self.clock = int(every_steps), float(every_seconds), clock
        self.done(env_steps)

    def due(self, env_steps: int, batch_s: float = 0.0) -> bool:
        if self.every_steps and env_steps >= self.next_step:
            return True
        return bool(self.every_seconds) and self.clock() - self.last + batch_s >= self.every_seconds

    def done(self, env_steps: int) -> None:
        """A checkpoint was written at ``env_steps``."""
        self.next_step = (env_steps // self.every_steps + 1) * self.every_steps if self.every_steps else 0
        self.last = self.clock()


class StopSignals:
    """While active (``with StopSignals() as stop:``), SIGINT and SIGTERM only set ``stop.received``.

    The trainer checkpoints at the next episode boundary and then calls :meth:`deliver`, which acts on the
    signal as the handler it replaced would have (Ctrl-C raises KeyboardInterrupt, SIGTERM terminates).
    A second signal while one is pending acts at once.  Inactive outside the main thread, and for a
    signal the process ignores.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self):
        self.received: int | None = None
        self._previous: dict[int, Any] = {}

    def __enter__(self) -> "StopSignals":
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                prev = signal.getsignal(sig)
                if prev not in (signal.SIG_IGN, None):
                    self._previous[sig] = signal.signal(sig, self._handler)
        return self

    def __exit__(self, *exc) -> None:
        self._restore()

    @property
    def name(self) -> str:
        return signal.Signals(self.received).name if self.received is not None else ""

    def _handler(self, signum: int, frame) -> None:
        if self.received is None:
            self.received = signum
        else:
            self.deliver(signum, frame)

    def _restore(self) -> None:
        for sig, prev in self._previous.items():
            signal.signal(sig, prev)
        self._previous = {}

    def deliver(self, signum: int | None = None, frame=None) -> None:
        """Restore the previous handlers and act on the received signal as they would."""
        signum = self.received if signum is None else signum
        prev = self._previous.get(signum, signal.SIG_DFL)
        self._restore()
        self.received = None
        if callable(prev):
            prev(signum, frame)
        elif prev == signal.SIG_DFL:
            signal.raise_signal(signum)
