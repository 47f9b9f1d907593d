"""One workflow per results folder (docs/workflow.md, "One workflow per results folder").

Snakemake's own lock lives in the working directory (.snakemake/), so two workflows started from
different --directory would otherwise share one results: and delete each other's outputs as
incomplete. `hold` takes a POSIX lock (fcntl.lockf, also on NFS) in the results folder, held by
this process: the kernel drops it when the process ends, however it ends, so a killed Snakemake
leaves no stale lock. Plain Python (workflow/rules/common.smk calls it at onstart).
"""
import datetime
import fcntl
import os
import socket
from pathlib import Path

RESULTS_LOCK = ".workflow.lock"
_HELD = []  # the open lock files: held while this process lives


class ResultsInUse(Exception):
    """The results folder's lock is held by another process."""


def hold(root) -> Path:
    """Take the results folder's lock and write the holder (pid, host, working directory, start
    time) into it; returns the lock file's path. Raises ResultsInUse, naming the holder."""
    folder = Path(root).resolve()
    folder.mkdir(parents=True, exist_ok=True)
    handle = open(folder / RESULTS_LOCK, "a+")
    try:
        fcntl.lockf(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        handle.seek(0)
        holder = " ".join(handle.read(400).split()) or "another process"
        handle.close()
        raise ResultsInUse(
            f"results folder {folder} is in use by another Snakemake ({holder}); nothing was "
            "started. Wait for it to end, or give this workflow another `results:` "
            "(docs/workflow.md)") from None
    handle.seek(0)
    handle.truncate()
    since = datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")
    handle.write(f"pid {os.getpid()} on {socket.gethostname()}, working directory "
                 f"{Path.cwd()}, since {since}\n")
    handle.flush()
    _HELD.append(handle)
    return folder / RESULTS_LOCK
