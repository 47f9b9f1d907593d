"""Learning curves from elsewhere (docs/results.md): another suite's, a paper's released logs, a
user's own code. They enter the analysis at the tidy table, as variants named
`<algorithm>@<name>` and labelled with their source, and from there reach the results tables,
the learning curves and the rliable figures like any run.

A curve set is two files:

- a descriptor YAML: `name` (short id, [A-Za-z0-9._-]), `source` (where the curves come from),
  `protocol` (how they were evaluated), `citation`, optional `csv` (the data file, relative to
  the YAML; default the YAML's name with .csv) and `label` (the legend's suffix; default name);
- the CSV: columns suite, task, algorithm, seed, step, return (one row per evaluation; other
  columns are ignored). task must be a task of this suite (envs.TASKS) and suite its suite.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

from .bundle import sha256

COLUMNS = ("suite", "task", "algorithm", "seed", "step", "return")
DESCRIPTOR_KEYS = {"name", "source", "protocol", "citation", "csv", "label"}
REQUIRED_KEYS = ("name", "source", "protocol", "citation")
NAME = re.compile(r"^[A-Za-z0-9][A-Za-z0-9._-]*$")


class CurvesError(Exception):
    """A curve file that cannot be used; one line naming the file and the fault."""


@dataclass
class CurveSet:
    name: str
    descriptor: str
    csv: str
    meta: dict
    frame: pd.DataFrame          # COLUMNS, typed
    sha256: str

    def variant(self, algorithm: str) -> str:
        return f"{algorithm}@{self.name}"

    def label(self, algorithm: str) -> str:
        from algorithms.registry import DISPLAY_NAMES
        return f"{DISPLAY_NAMES.get(algorithm, algorithm)} ({self.meta.get('label', self.name)})"

    def variants(self, tasks) -> list[str]:
        rows = self.frame[self.frame["task"].isin(list(tasks))]
        return [self.variant(a) for a in sorted(rows["algorithm"].unique())]


def load_curve_set(descriptor, tasks: dict) -> CurveSet:
    """Read and check a descriptor and its CSV. tasks: {task id: suite} (envs.TASKS /
    envs.suite_of). Raises CurvesError with one line."""
    import yaml

    path = Path(descriptor)
    if not path.is_file():
        raise CurvesError(f"curves {descriptor}: file not found")
    try:
        meta = yaml.safe_load(path.read_text())
    except yaml.YAMLError as err:
        raise CurvesError(f"curves {path}: not valid YAML ({str(err).splitlines()[0]})") from None
    if not isinstance(meta, dict):
        raise CurvesError(f"curves {path}: expected a mapping with {', '.join(REQUIRED_KEYS)}")
    unknown = sorted(set(meta) - DESCRIPTOR_KEYS)
    if unknown:
        raise CurvesError(f"curves {path}: unknown key '{unknown[0]}'; valid: "
                          f"{', '.join(sorted(DESCRIPTOR_KEYS))}")
    for key in REQUIRED_KEYS:
        if not str(meta.get(key) or "").strip():
            raise CurvesError(f"curves {path}: '{key}' is missing or empty")
    name = str(meta["name"])
    if not NAME.match(name):
        raise CurvesError(f"curves {path}: name {name!r} must match {NAME.pattern}")
    csv = path.parent / str(meta.get("csv") or f"{path.stem}.csv")
    if not csv.is_file():
        raise CurvesError(f"curves {path}: its csv {csv} not found")
    data = csv.read_bytes()
    frame = _read_frame(csv, tasks)
    return CurveSet(name, str(path), str(csv), meta, frame, sha256(data))


def _read_frame(csv: Path, tasks: dict) -> pd.DataFrame:
    where = f"curves {csv}"
    try:
        frame = pd.read_csv(csv, dtype=str, keep_default_na=False)
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError) as err:
        raise CurvesError(f"{where}: unreadable CSV ({str(err).splitlines()[0]})") from None
    missing = [c for c in COLUMNS if c not in frame.columns]
    if missing:
        raise CurvesError(f"{where}: lacks column(s) {', '.join(missing)}; needs "
                          f"{', '.join(COLUMNS)}")
    if frame.empty:
        raise CurvesError(f"{where}: has a header but no rows")
    frame = frame[list(COLUMNS)].copy()
    for i, row in enumerate(frame.to_dict("records"), start=2):
        task = row["task"]
        if task not in tasks:
            raise CurvesError(f"{where}: line {i}: unknown task {task!r}; known tasks: "
                              f"{', '.join(tasks)}")
        if row["suite"] != tasks[task]:
            raise CurvesError(f"{where}: line {i}: task {task} is in suite "
                              f"{tasks[task]}, not {row['suite']!r}")
        if not NAME.match(row["algorithm"]):
            raise CurvesError(f"{where}: line {i}: algorithm {row['algorithm']!r} must match "
                              f"{NAME.pattern}")
        for column, integer in (("seed", True), ("step", True), ("return", False)):
            text = row[column]
            if not _is_number(text, integer):
                kind = "a whole number >= 0" if integer else "a finite number"
                raise CurvesError(f"{where}: line {i}: {column} = {text!r} is not {kind}")
    frame["seed"] = frame["seed"].astype(float).astype("int64")
    frame["step"] = frame["step"].astype(float).astype("int64")
    frame["return"] = frame["return"].astype(float)
    dup = frame.duplicated(["task", "algorithm", "seed", "step"], keep=False)
    if dup.any():
        first = frame[dup].iloc[0]
        raise CurvesError(f"{where}: duplicate rows for task {first['task']}, algorithm "
                          f"{first['algorithm']}, seed {first['seed']}, step {first['step']}")
    return frame


def _is_number(text: str, integer: bool) -> bool:
    try:
        value = float(text)
    except ValueError:
        return False
    if not math.isfinite(value):
        return False
    return not integer or (value >= 0 and value == int(value))


def tidy_rows(curves: CurveSet, experiment: str, tasks) -> pd.DataFrame:
    """The curve set's rows on `tasks` in the tidy table's columns (analysis.tidy)."""
    from .tidy import TIDY_COLUMNS

    f = curves.frame[curves.frame["task"].isin(list(tasks))].sort_values(
        ["task", "algorithm", "seed", "step"])
    out = pd.DataFrame({
        "experiment": experiment, "suite": f["suite"], "task": f["task"],
        "variant": [curves.variant(a) for a in f["algorithm"]], "algo": f["algorithm"],
        "seed": f["seed"], "step": f["step"], "return": f["return"], "return_std": math.nan,
        "wall_s": math.nan, "status": "finished", "diverged": False,
        "budget": f.groupby(["task", "algorithm", "seed"])["step"].transform("max"),
        "run_dir": curves.csv, "diverged_at": math.nan, "source": f"curves:{curves.name}",
        "commit": "outside"})
    return out[TIDY_COLUMNS].reset_index(drop=True)
