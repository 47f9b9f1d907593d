"""Runs -> one tidy table.

A *record* names one seed's run folder (docs/design.md, "Run directory"):
``{"experiment", "suite", "task", "variant", "algo", "seed", "run_dir"}`` where run_dir is the
``seed{S}`` folder holding eval.csv, diagnostics.csv and run.json.

Bad inputs never stop the analysis: a run whose files are missing or corrupt is skipped and one
line naming the file and the fault is added to the problem list (``frame.attrs["problems"]``,
and to the ``problems`` list argument when one is given). A run whose status is ``diverged`` is
kept and flagged (column ``diverged``).
"""
from __future__ import annotations

import csv
import io
import json
import logging
import math
from pathlib import Path

import pandas as pd

from algorithms.stages import recorded_state

from .io import is_file, read_bytes, write_text

log = logging.getLogger(__name__)

RECORD_KEYS = ["experiment", "suite", "task", "variant", "algo", "seed"]
EVAL_REQUIRED = ["step", "return_mean"]
# paused: stopped at a stage short of its budget (`until`), its checkpoint kept to go on
STATUSES = ("running", "stopped", "paused", "finished", "diverged", "failed")
TIDY_COLUMNS = RECORD_KEYS + ["step", "return", "return_std", "wall_s", "status", "diverged",
                              "budget", "run_dir", "diverged_at", "source", "commit"]


class RunFileError(Exception):
    """One file of one run is missing or corrupt; the message is one line naming the fault."""


def _check_record(record) -> dict:
    missing = [k for k in RECORD_KEYS + ["run_dir"] if k not in record]
    if missing:
        raise ValueError(f"record {record!r} lacks key(s) {', '.join(missing)}")
    out = {k: record[k] for k in RECORD_KEYS}
    out["seed"] = int(out["seed"])
    out["run_dir"] = Path(record["run_dir"])
    # where the run came from (local, a bundle, docs/results.md) and, for a longer run standing
    # in for a shorter one (import_longer_budgets), the step it is cut at
    out["source"] = str(record.get("source", "local"))
    out["max_step"] = record.get("max_step")
    return out


def _number(text: str, path: Path, line: int, column: str) -> float:
    if text.strip() == "":
        raise RunFileError(f"{path}: line {line}: empty '{column}' (truncated file?)")
    try:
        return float(text)
    except ValueError:
        raise RunFileError(f"{path}: line {line}: '{column}' = {text!r} is not a number") from None


def read_strict_csv(path: Path, required: list[str], allow_empty: bool = False) -> pd.DataFrame:
    """Read a CSV whose every row must have as many fields as the header and whose `required`
    columns must be numbers (other columns: numbers or, if allow_empty, empty = NaN).
    Raises RunFileError with a one-line message otherwise."""
    path = Path(path)
    if not is_file(path):
        raise RunFileError(f"{path}: file is missing")
    try:
        rows = list(csv.reader(io.StringIO(read_bytes(path).decode(), newline="")))
    except (OSError, UnicodeDecodeError, csv.Error) as err:
        raise RunFileError(f"{path}: unreadable ({err})") from None
    if not rows:
        raise RunFileError(f"{path}: file is empty (no header)")
    header = [h.strip() for h in rows[0]]
    absent = [c for c in required if c not in header]
    if absent:
        raise RunFileError(f"{path}: header lacks column(s) {', '.join(absent)}")
    data = rows[1:]
    if not data:
        raise RunFileError(f"{path}: has a header but no rows")
    columns = {c: [] for c in header}
    for i, row in enumerate(data, start=2):
        if len(row) != len(header):
            raise RunFileError(f"{path}: line {i} has {len(row)} fields, expected {len(header)} "
                               f"(truncated or corrupt file)")
        for column, text in zip(header, row):
            if column == "returns":  # eval.csv's ';'-joined episode returns: kept as text
                columns[column].append(text)
            elif allow_empty and column not in required and text.strip() == "":
                columns[column].append(math.nan)
            else:
                columns[column].append(_number(text, path, i, column))
    frame = pd.DataFrame(columns)
    steps = frame["step"]
    if (steps != steps.round()).any() or (steps < 0).any():
        raise RunFileError(f"{path}: 'step' holds values that are not whole non-negative numbers")
    frame["step"] = steps.astype("int64")
    if not steps.is_monotonic_increasing or steps.duplicated().any():
        raise RunFileError(f"{path}: 'step' is not strictly increasing")
    return frame


def read_run_json(path: Path) -> dict:
    path = Path(path)
    if not is_file(path):
        raise RunFileError(f"{path}: file is missing")
    try:
        data = json.loads(read_bytes(path).decode())
    except (OSError, UnicodeDecodeError) as err:
        raise RunFileError(f"{path}: unreadable ({err})") from None
    except json.JSONDecodeError as err:
        raise RunFileError(f"{path}: not valid JSON ({err.msg} at line {err.lineno} "
                           f"column {err.colno})") from None
    if not isinstance(data, dict):
        raise RunFileError(f"{path}: top level is {type(data).__name__}, expected an object")
    return data


def _report(problems: list, line: str):
    log.warning(line)
    problems.append(line)


def _run_meta(rec: dict, problems: list) -> dict:
    """run.json's status and budget for one record; raises RunFileError if unusable."""
    run = read_run_json(rec["run_dir"] / "run.json")
    path = rec["run_dir"] / "run.json"
    status = recorded_state(run)
    if status not in STATUSES:
        _report(problems, f"WARNING {path}: status {status!r} is not one of "
                          f"{', '.join(STATUSES)}; kept as 'unknown'")
        status = "unknown"
    for key in ("algo", "task", "seed"):
        if key in run and str(run[key]) != str(rec[key]):
            _report(problems, f"WARNING {path}: {key} = {run[key]!r} but the record says "
                              f"{rec[key]!r}; the record's value is used")
    hp = run.get("hyperparams") if isinstance(run.get("hyperparams"), dict) else {}
    budget = hp.get("steps")
    return {"status": status, "budget": int(budget) if isinstance(budget, (int, float)) else None,
            "run": run}


def _readable_runs(records, filename, required, problems):
    """(record, run.json meta, the run's `filename` table) for each record whose files read;
    the others are skipped and reported in `problems`."""
    for record in records:
        rec = _check_record(record)
        try:
            meta = _run_meta(rec, problems)
            table = read_strict_csv(rec["run_dir"] / filename, required, allow_empty=True)
        except RunFileError as err:
            _report(problems, f"SKIPPED {err}")
            continue
        if rec["max_step"] is not None:
            table, meta = _cut_at(table, meta, int(rec["max_step"]))
        yield rec, meta, table


def _cut_at(table, meta, max_step):
    """A longer run standing in for a shorter one: its rows up to max_step, its budget
    max_step, and its status as it was at max_step (finished when it got there)."""
    run = meta["run"]
    divergence = run.get("divergence") if isinstance(run.get("divergence"), dict) else {}
    status = meta["status"]
    if status in ("diverged", "failed", "running", "stopped", "paused"):
        reached = status != "diverged" and (run.get("steps_done") or 0) >= max_step
        if (status == "diverged" and divergence.get("step", math.inf) > max_step) or reached:
            status = "finished"
    if status == "finished" and meta["status"] == "diverged":
        run = {k: v for k, v in run.items() if k != "divergence"}
    return (table[table["step"] <= max_step].reset_index(drop=True),
            {**meta, "status": status, "budget": max_step, "run": run})


def load_runs(records, problems: list | None = None) -> pd.DataFrame:
    """One row per (run, evaluation): columns TIDY_COLUMNS.

    ``return`` is eval.csv's return_mean, ``return_std`` its return_std, ``wall_s`` its wall_s;
    ``status`` comes from run.json, ``diverged`` is status == 'diverged', ``budget`` is run.json's
    hyperparams.steps (else the last evaluated step). Runs with a missing or corrupt eval.csv or
    run.json are skipped and reported (see the module docstring)."""
    problems = [] if problems is None else problems
    frames = []
    for rec, meta, ev in _readable_runs(records, "eval.csv", EVAL_REQUIRED, problems):
        frame = pd.DataFrame({
            **{k: rec[k] for k in RECORD_KEYS},
            "step": ev["step"],
            "return": ev["return_mean"],
            "return_std": ev["return_std"] if "return_std" in ev else math.nan,
            "wall_s": ev["wall_s"] if "wall_s" in ev else math.nan,
            "status": meta["status"],
            "diverged": meta["status"] == "diverged",
            "budget": meta["budget"] if meta["budget"] is not None else int(ev["step"].max()),
            "run_dir": str(rec["run_dir"]),
        })
        run = meta["run"]
        divergence = run.get("divergence") if isinstance(run.get("divergence"), dict) else {}
        frame["diverged_at"] = divergence.get("step", math.nan)
        frame["source"] = rec["source"]
        frame["commit"] = str(run.get("git_commit") or "unknown")
        if meta["status"] == "diverged":
            _report(problems, f"DIVERGED {rec['run_dir']}: at step {divergence.get('step', '?')}"
                              f" ({divergence.get('quantity', 'not finite')}); kept and flagged")
        elif meta["status"] == "failed":
            _report(problems, f"FAILED {rec['run_dir']}: {run.get('error', 'no message')}; its "
                              f"evaluations up to step {int(ev['step'].max())} are kept")
        frames.append(frame)
    tidy = pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        {c: pd.Series(dtype="object") for c in TIDY_COLUMNS})
    tidy = tidy[TIDY_COLUMNS]
    tidy.attrs["problems"] = list(problems)
    return tidy


def load_diagnostics(records, problems: list | None = None) -> pd.DataFrame:
    """Wide table: RECORD_KEYS + step + every diagnostic column found (NaN where a run lacks
    one or a row left it empty) + status, diverged. Runs with a missing or corrupt
    diagnostics.csv or run.json are skipped and reported."""
    problems = [] if problems is None else problems
    frames = []
    for rec, meta, diag in _readable_runs(records, "diagnostics.csv", ["step"], problems):
        keys = pd.DataFrame({k: [rec[k]] * len(diag) for k in RECORD_KEYS})
        frame = pd.concat([keys, diag.reset_index(drop=True)], axis=1)
        frame["status"] = meta["status"]
        frame["diverged"] = meta["status"] == "diverged"
        frames.append(frame)
    if not frames:
        out = pd.DataFrame({c: pd.Series(dtype="object")
                            for c in RECORD_KEYS + ["step", "status", "diverged"]})
    else:
        out = pd.concat(frames, ignore_index=True)
        first = RECORD_KEYS + ["step"]
        out = out[first + [c for c in out.columns if c not in first + ["status", "diverged"]]
                  + ["status", "diverged"]]
    out.attrs["problems"] = list(problems)
    return out


def with_defaults(frame: pd.DataFrame) -> pd.DataFrame:
    """A tidy table built by hand (not by load_runs) may lack status / diverged / budget:
    fill them as for finished runs whose budget is their last evaluated step."""
    missing = [c for c in ("status", "diverged", "budget") if c not in frame.columns]
    if not missing:
        return frame
    frame = frame.copy()
    if "status" in missing:
        frame["status"] = "finished"
    if "diverged" in missing:
        frame["diverged"] = frame["status"] == "diverged"
    if "budget" in missing:
        keys = [k for k in RECORD_KEYS if k in frame.columns]
        frame["budget"] = frame.groupby(keys)["step"].transform("max") if len(frame) else []
    return frame


def write_problems(problems, path) -> Path:
    """The problem lines, one per line ('no problems' when there are none)."""
    lines = list(problems)
    return write_text(path, ("\n".join(lines) if lines else "no problems") + "\n")
