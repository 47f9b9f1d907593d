"""The analysis's output files, through the project's one atomic writer (algorithms/io.py)."""
from __future__ import annotations

import os
from pathlib import Path

from algorithms.io import write_atomic, write_text_atomic


def write_text(path, text: str) -> Path:
    return write_text_atomic(path, text)


def write_csv(path, frame) -> Path:
    """A DataFrame as CSV without the index."""
    return write_atomic(path, lambda f: frame.to_csv(f, index=False, lineterminator="\n"))


def save_figure(fig, out_prefix) -> list[Path]:
    """Write `fig` as out_prefix.pdf and out_prefix.png (each atomically) and close it."""
    import matplotlib.pyplot as plt

    paths = []
    for fmt in ("pdf", "png"):
        path = Path(f"{out_prefix}.{fmt}")
        paths.append(write_atomic(path, lambda f: fig.savefig(f, format=fmt, dpi=150,
                                                              bbox_inches="tight"), mode="wb"))
    plt.close(fig)
    return paths


# ------------------------------------------------------------------ reading, local or in a bundle
# A run inside a bundle (analysis/bundle.py) is named by the bundle's path, BUNDLE_SEP and the
# member's path in the archive, e.g. /data/grid.zip!/runs/Hopper-v5/td3/steps.../seed0/eval.csv:
# the analysis reads it in place, nothing is unpacked.
BUNDLE_SEP = "!/"


def split_bundle_path(path) -> tuple[str, str] | None:
    """(archive path, member path) of a path inside a bundle, or None for a plain file."""
    text = str(path)
    if BUNDLE_SEP not in text:
        return None
    archive, member = text.split(BUNDLE_SEP, 1)
    return archive, member


_ARCHIVES = {}


def _archive(path):
    """One open ZipFile per archive and process (reopened when the file changed)."""
    import zipfile

    stat = os.stat(path)
    key = os.path.abspath(path)
    cached = _ARCHIVES.get(key)
    if cached is None or cached[0] != (stat.st_size, stat.st_mtime_ns):
        cached = ((stat.st_size, stat.st_mtime_ns), zipfile.ZipFile(path))
        _ARCHIVES[key] = cached
    return cached[1]


def read_bytes(path) -> bytes:
    """The bytes of a plain file or of a bundle member; FileNotFoundError when absent."""
    inside = split_bundle_path(path)
    if inside is None:
        with open(path, "rb") as f:
            return f.read()
    archive, member = inside
    try:
        return _archive(archive).read(member)
    except KeyError:
        raise FileNotFoundError(f"{path}: not in the bundle") from None


def is_file(path) -> bool:
    inside = split_bundle_path(path)
    if inside is None:
        return Path(path).is_file()
    archive, member = inside
    try:
        return member in _archive(archive).NameToInfo
    except OSError:
        return False
