"""The analysis's output files, through the project's one atomic writer (algorithms/io.py)."""
from __future__ import annotations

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
