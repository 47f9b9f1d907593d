"""What protects a run folder before a training process writes into it (docs/checkpoint.md,
"Protection"):

- RunLock: one writer per seed, an exclusive flock on DIR/.seed{S}.lock for each seed the
  process trains, held for the life of the process; processes training other seeds into the
  same DIR (the workflow's seeds_per_job = 1) run side by side. The kernel drops it when the
  process dies, SIGKILL included, so no stale lock is ever left; a second process for the same
  seed is refused at once, naming the holder's PID.
- finished_state: what DIR already holds for the seeds asked for. A finished run of the same
  configuration makes the command a no-op; a finished run of another configuration (or
  algorithm) is refused unless --fresh.
"""
import errno
import fcntl
import json
import os
from pathlib import Path

LOCK_NAME = ".lock"


def seed_lock_name(seed) -> str:
    return f".seed{seed}.lock"


class RunFolderBusy(RuntimeError):
    """Another process holds the folder's lock; the message is one line."""


class FinishedRunConflict(RuntimeError):
    """The folder holds a finished run of another configuration; one line."""


class RunLock:
    """A non-blocking flock on DIR/NAME: exclusive, with the holder's PID written in it, or
    shared (every process of the folder holds DIR/.lock shared, which keeps out a process of
    the code before 2026-12-18: it took DIR/.lock exclusively, one writer per folder)."""

    def __init__(self, folder, name=LOCK_NAME, shared=False):
        self.path = Path(folder) / name
        self.shared = shared
        self.fd = None

    def acquire(self):
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o666)
        try:
            fcntl.flock(fd, (fcntl.LOCK_SH if self.shared else fcntl.LOCK_EX) | fcntl.LOCK_NB)
        except OSError as error:
            os.close(fd)
            if error.errno not in (errno.EAGAIN, errno.EACCES):
                raise
            raise RunFolderBusy(f"{self.path.parent} is being written by process "
                                f"{self.holder() or '?'} (lock {self.path}); wait for it or "
                                f"stop it") from None
        if not self.shared:  # shared holders leave an exclusive holder's PID for the message
            os.ftruncate(fd, 0)
            os.write(fd, f"{os.getpid()}\n".encode())
        self.fd = fd
        return self

    def holder(self):
        try:
            return int(self.path.read_text().split()[0])
        except (OSError, ValueError, IndexError):
            return None

    def release(self):
        if self.fd is not None:
            os.close(self.fd)  # closing the descriptor drops the flock
            self.fd = None

    def __enter__(self):
        return self.acquire()

    def __exit__(self, *exc):
        self.release()


def _read_record(path: Path):
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def finished_state(out, seeds, same_config):
    """('none' | 'finished' | 'mixed', detail) for the seed folders of `seeds` in `out`.

    same_config(record) -> None when a finished run.json matches this run, else a short
    description of the difference. 'finished': every seed holds a finished run of this
    configuration (nothing to do). Raises FinishedRunConflict when any seed holds a finished
    run of another configuration. 'mixed': some seeds finished, others not (retrain them all:
    the seeds of one process train together)."""
    finished = []
    for seed in seeds:
        record = _read_record(Path(out) / f"seed{seed}" / "run.json")
        if not record or record.get("status") != "finished":
            continue
        difference = same_config(record)
        if difference:
            raise FinishedRunConflict(
                f"{Path(out) / f'seed{seed}'} holds a finished run of another configuration "
                f"({difference}); choose another --out, or pass --fresh to replace it (its "
                f"files stay until the new run's first evaluation is written)")
        finished.append(seed)
    if not finished:
        return "none", []
    return ("finished" if len(finished) == len(seeds) else "mixed"), finished
