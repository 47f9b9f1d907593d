"""The project's one atomic writer: every result file, table, figure and checkpoint is written to
a temporary file beside its target, flushed and fsynced, given the mode a plain open() would
have given it (0666 less the umask: mkstemp's 0600 would hide results from a group on a shared
cluster), renamed over the target, and the folder fsynced. A reader, a kill or a power cut never
sees half a file: the target holds the old content or the new."""
import csv
import errno
import json
import os
import subprocess
import tempfile
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _disk_full(error, folder) -> bool:
    if isinstance(error, OSError):
        return error.errno == errno.ENOSPC
    if not isinstance(error, RuntimeError):
        return False
    try:
        stat = os.statvfs(folder)
    except OSError:
        return False
    return stat.f_bavail * stat.f_frsize < (1 << 20) or "unexpected pos" in str(error)


def fsync_dir(folder) -> None:
    """Make a rename in `folder` durable (best effort: some filesystems refuse a dir fsync)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_atomic(path, write, mode="w", before_replace=None):
    """Call write(file) on a temporary file in path's folder (text mode "w", or "wb"), then make
    it path as above; before_replace(temporary path), if given, runs just before the rename (a
    checkpoint hashes its file there). Returns path. On any error the temporary file is removed
    and the target is untouched."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, mode, **({} if "b" in mode else {"newline": ""})) as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.chmod(tmp, 0o666 & ~_umask())
        if before_replace is not None:
            before_replace(Path(tmp))
        os.replace(tmp, path)
    except BaseException as error:
        full = _disk_full(error, path.parent)
        if os.path.exists(tmp):
            os.unlink(tmp)
        if full:  # torch.save reports a full disk as "unexpected pos ...": name it
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), str(path)) from error
        raise
    fsync_dir(path.parent)
    return path


def write_text_atomic(path, text: str):
    return write_atomic(path, lambda f: f.write(text))


def write_csv_atomic(path, columns, rows):
    def write(f):
        writer = csv.writer(f)
        writer.writerow(columns)
        writer.writerows(rows)
    return write_atomic(path, write)


def write_json_atomic(path, obj):
    return write_atomic(path, lambda f: json.dump(obj, f, indent=1, default=str))


def git_commit():
    """The commit of this code (recorded in run.json, bundles and provenance sidecars), or None
    outside a git checkout."""
    try:
        return subprocess.run(["git", "rev-parse", "HEAD"], cwd=Path(__file__).parent,
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return None
