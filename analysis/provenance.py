"""Which sources fed a table or a figure (docs/results.md, "Provenance"): beside every table and
figure PREFIX.{md,csv,pdf,...} a sidecar PREFIX.sources.json lists the local runs, the bundles
(manifest ids), the outside curve files and the code commits behind it. It is computed from the
tidy tables the output was made from (their `source`, `run_dir` and `commit` columns), the one
place where runs, bundles and outside curves enter the analysis."""
from __future__ import annotations

import json
from pathlib import Path

import pandas as pd

from .io import split_bundle_path, write_text

SUFFIX = ".sources.json"


def tidy_table_of(path) -> Path:
    """results/tidy/E_diagnostics.csv (or _value_profiles.csv, _problems.txt) -> E.csv."""
    path = Path(path)
    stem = path.stem
    for suffix in ("_diagnostics", "_value_profiles", "_problems"):
        if stem.endswith(suffix):
            return path.with_name(stem.removesuffix(suffix) + ".csv")
    return path


def sources_of(tidy: pd.DataFrame) -> dict:
    """{local_runs, bundles: [{id, path, runs}], curves: [{name, file, runs}], commits}."""
    if tidy.empty or "source" not in tidy.columns:
        return {"local_runs": 0, "bundles": [], "curves": [], "commits": []}
    runs = tidy.drop_duplicates(["task", "variant", "seed", "run_dir"])
    out = {"local_runs": int((runs["source"] == "local").sum()), "bundles": [], "curves": []}
    for source, group in runs.groupby("source"):
        if source.startswith("bundle:"):
            paths = sorted({split_bundle_path(d)[0] for d in group["run_dir"]
                            if split_bundle_path(d)})
            out["bundles"].append({"id": source.removeprefix("bundle:"), "path": paths,
                                   "runs": int(len(group))})
        elif source.startswith("curves:"):
            out["curves"].append({"name": source.removeprefix("curves:"),
                                  "file": sorted(set(group["run_dir"])), "runs": int(len(group))})
    out["commits"] = sorted({str(c) for c in runs.get("commit", []) if str(c) != "outside"})
    return out


def merge(items) -> dict:
    out = {"local_runs": 0, "bundles": {}, "curves": {}, "commits": set()}
    for s in items:
        out["local_runs"] += s["local_runs"]
        for b in s["bundles"]:
            prev = out["bundles"].setdefault(b["id"], {**b, "runs": 0})
            prev["runs"] += b["runs"]
        for c in s["curves"]:
            prev = out["curves"].setdefault(c["name"], {**c, "runs": 0})
            prev["runs"] += c["runs"]
        out["commits"].update(s["commits"])
    return {"local_runs": out["local_runs"], "bundles": list(out["bundles"].values()),
            "curves": list(out["curves"].values()), "commits": sorted(out["commits"])}


def write_sidecar(prefix, inputs, code_commit: str | None = None) -> Path:
    """PREFIX.sources.json from the tidy tables behind `inputs` (any files of results/tidy/;
    other inputs are ignored). code_commit: the commit of the code that drew the output."""
    tables = sorted({tidy_table_of(p) for p in inputs if Path(p).parent.name == "tidy"})
    found = []
    for t in tables:
        try:
            found.append(sources_of(pd.read_csv(t, dtype={"commit": str})))
        except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError):
            continue
    info = merge(found)
    info["tidy_tables"] = [str(t) for t in tables]
    if code_commit:
        info["drawn_by_commit"] = code_commit
    return write_text(f"{prefix}{SUFFIX}", json.dumps(info, indent=1) + "\n")


def summary_line(info: dict) -> str:
    """One line for the report: '12 local runs; bundle 3f2a.. (40 runs); curves sb3 (10 runs)'."""
    parts = []
    if info.get("local_runs"):
        parts.append(f"{info['local_runs']} local runs")
    parts += [f"bundle {b['id'][:12]} ({b['runs']} runs)" for b in info.get("bundles", [])]
    parts += [f"curves {c['name']} ({c['runs']} runs)" for c in info.get("curves", [])]
    commits = info.get("commits", [])
    if commits:
        parts.append(f"code {', '.join(c[:8] for c in commits)}")
    return "; ".join(parts) or "no runs"
