"""Tidy table -> the paper's tables (Markdown, LaTeX, CSV), each one function.

- `results_table`: Table tab:mojoco_res (mean ± std over seeds at given steps), optionally joined
  with the paper's own numbers;
- `runtime_table`: Table tab:consumer_time (wall-clock hours, projected 2M-step hours, memory);
- `hyperparameter_table`: Table all_hyper, generated from the algorithm registry.

Choices (docs/analysis.md): std is the population std (ddof = 0, numpy's default) unless `ddof`
says otherwise; a cell uses the evaluation at exactly the requested step, never a neighbour.
"""
from __future__ import annotations

import io
import json
import logging
import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np
import pandas as pd

from . import stats
from .io import read_bytes, write_csv, write_text
from .names import (PAPER_ROW_ALIASES, PAPER_TASK_IDS, algo_sort_key, display_name,
                    parse_step_label, step_label)
from .tidy import RunFileError, read_run_json, with_defaults

log = logging.getLogger(__name__)

STD_DDOF = 0
PROJECTION_STEPS = 2_000_000
RESULT_COLUMNS = ["task", "step", "variant", "mean", "std", "n_seeds", "note", "best", "cell"]


# ----------------------------------------------------------------------------------- helpers
def _fmt(value: float, decimals: int) -> str:
    if value is None or not np.isfinite(value):
        return "n/a"
    text = f"{value:.{decimals}f}"
    return "0" if text in ("-0", "-0." + "0" * decimals) and decimals == 0 else text


def latex_escape(text) -> str:
    out = str(text)
    for char, repl in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("$", r"\$"),
                       ("#", r"\#"), ("_", r"\_"), ("{", r"\{"), ("}", r"\}"),
                       ("~", r"\textasciitilde{}"), ("^", r"\textasciicircum{}")):
        out = out.replace(char, repl)
    return out.replace(r"\textbackslash\{\}", r"\textbackslash{}")


def _md_escape(text) -> str:
    return str(text).replace("|", r"\|")


def markdown_table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(_md_escape(h) for h in header) + " |",
             "|" + "|".join(["---"] * len(header)) + "|"]
    lines += ["| " + " | ".join(_md_escape(c) for c in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def _read_table(ref) -> pd.DataFrame:
    return ref.copy() if isinstance(ref, pd.DataFrame) else pd.read_csv(ref)


# ----------------------------------------------------------------------------- results table
def _missing_reason(runs: pd.DataFrame, seed: int, step: int) -> str:
    """Why seed `seed` has no evaluation at `step`, in a few words."""
    rows = runs[runs["seed"] == seed]
    if rows.empty:
        return "no run"
    last = int(rows["step"].max())
    status = rows["status"].iloc[0]
    budget = rows["budget"].iloc[0]
    budget = int(budget) if budget is not None and np.isfinite(budget) else last
    if step > last:
        if status in ("running", "stopped"):
            return f"{status}, at {last}"
        if status == "diverged":
            at = rows["diverged_at"].iloc[0] if "diverged_at" in rows else math.nan
            return f"diverged at {int(at) if np.isfinite(at) else last}"
        if status == "failed":
            return f"failed at {last}"
        if budget < step:
            return f"budget {budget}"
        return f"ended at {last}"
    return f"no eval at step {step}"


def _cell_stats(runs: pd.DataFrame, step: int, ddof: int, expected_seeds=()):
    """(mean, std, n, note, partial) of one (task, variant, step) over seeds; runs non-empty.
    expected_seeds: the seeds the config asked for (a seed without any run counts as lacking)."""
    seeds = sorted(set(runs["seed"].unique()) | set(expected_seeds))
    at = runs[runs["step"] == step]
    values = at["return"].astype(float)
    finite = at[np.isfinite(values)]
    notes = []
    reasons = {}
    for seed in seeds:
        if seed not in set(at["seed"]):
            reasons.setdefault(_missing_reason(runs, seed, step), []).append(seed)
    nonfinite = sorted(set(at["seed"]) - set(finite["seed"]))
    if nonfinite:
        reasons.setdefault("return not finite", []).extend(nonfinite)
    diverged = sorted(set(finite.loc[finite["diverged"].astype(bool), "seed"]))
    n = len(finite)
    if n == 0:
        text = "; ".join(reasons) if reasons else "no data"
        return math.nan, math.nan, 0, f"n/a ({text})", True
    mean = float(finite["return"].mean())
    std = float(finite["return"].std(ddof=ddof)) if n > ddof else math.nan
    for reason, which in reasons.items():
        notes.append(f"seed(s) {','.join(map(str, which))}: {reason}")
    if diverged:
        notes.append(f"seed(s) {','.join(map(str, diverged))} diverged (kept)")
    partial = n < len(seeds)
    note = f"{n}/{len(seeds)} seeds; " + "; ".join(notes) if partial else "; ".join(notes)
    return mean, std, n, note, partial


def results_cells(tidy: pd.DataFrame, steps, variants, tasks, ddof: int = STD_DDOF,
                  decimals: int = 0, expected_seeds=()) -> pd.DataFrame:
    """The long table behind `results_table` (columns RESULT_COLUMNS)."""
    tidy = with_defaults(tidy)
    keys = ["task", "variant", "seed", "step"]
    dup = tidy[tidy.duplicated(keys, keep=False)]
    if not dup.empty:
        first = dup.iloc[0]
        raise ValueError(f"the tidy table holds several rows for task {first['task']}, variant "
                         f"{first['variant']}, seed {first['seed']}, step {first['step']} "
                         f"(several experiments?): filter it to one experiment first")
    rows = []
    for task in tasks:
        for step in steps:
            step = int(step)
            row = []
            for variant in variants:
                runs = tidy[(tidy["task"] == task) & (tidy["variant"] == variant)]
                if runs.empty:
                    row.append(dict(task=task, step=step, variant=variant, mean=math.nan,
                                    std=math.nan, n_seeds=0, note="missing", cell="missing"))
                    continue
                # outside curves (analysis/curves.py) have their own seeds, not the config's
                outside = "source" in runs and runs["source"].astype(str).str.startswith(
                    "curves:").all()
                mean, std, n, note, partial = _cell_stats(runs, step, ddof,
                                                          () if outside else expected_seeds)
                if n == 0:
                    cell = note
                else:
                    cell = f"{_fmt(mean, decimals)} ± {_fmt(std, decimals)}"
                    if partial:
                        cell += f" ({note.split(';')[0]})"
                row.append(dict(task=task, step=step, variant=variant, mean=mean, std=std,
                                n_seeds=n, note=note, cell=cell))
            shown = [round(r["mean"], decimals) for r in row if np.isfinite(r["mean"])]
            top = max(shown) if shown else None
            for r in row:
                r["best"] = bool(top is not None and np.isfinite(r["mean"])
                                 and round(r["mean"], decimals) == top)
            rows.extend(row)
    return pd.DataFrame(rows, columns=RESULT_COLUMNS)


def _results_markdown(cells, steps, variants, tasks, labels) -> str:
    header = ["Task", "Step"] + [display_name(v, labels) for v in variants]
    rows = []
    for task in tasks:
        for i, step in enumerate(steps):
            sub = cells[(cells["task"] == task) & (cells["step"] == int(step))].set_index("variant")
            row = [task if i == 0 else "", step_label(step)]
            for v in variants:
                c = sub.loc[v]
                row.append(f"**{c['cell']}**" if c["best"] else c["cell"])
            rows.append(row)
    return markdown_table(header, rows)


def _results_latex(cells, steps, variants, tasks, labels) -> str:
    head = " & ".join(["Tasks", "Time Steps"] + [latex_escape(display_name(v, labels))
                                                  for v in variants])
    lines = [r"\begin{tabular}{ll" + "c" * len(variants) + "}", r"\toprule", head + r" \\",
             r"\midrule"]
    for k, task in enumerate(tasks):
        for i, step in enumerate(steps):
            sub = cells[(cells["task"] == task) & (cells["step"] == int(step))].set_index("variant")
            first = (rf"\multirow{{{len(steps)}}}{{*}}{{{latex_escape(task)}}}" if i == 0 else "")
            row = [first, step_label(step)]
            for v in variants:
                c = sub.loc[v]
                text = latex_escape(c["cell"]).replace(" ± ", r"$\pm$")
                row.append(r"\bf " + text if c["best"] else text)
            lines.append(" & ".join(row) + r" \\")
        lines.append(r"\midrule" if k < len(tasks) - 1 else r"\bottomrule")
    if not tasks:
        lines.append(r"\bottomrule")
    lines.append(r"\end{tabular}")
    return "\n".join(lines) + "\n"


def load_paper_results(paper_ref) -> pd.DataFrame:
    """The transcribed paper table (tables/paper/gym_results.csv) with our task ids in `task`
    and integer steps (step labels such as '200K' are accepted); each PAPER_ROW_ALIASES task
    gets a copy of its paper rows (Hopper-v4 those of Hopper-v5, both the paper's Hopper-v3)."""
    paper = _read_table(paper_ref)
    if "task" not in paper.columns:
        unknown = sorted(set(paper["task_paper_id"]) - set(PAPER_TASK_IDS))
        if unknown:
            raise ValueError(f"paper task id(s) {', '.join(unknown)} have no mapping in "
                             f"analysis.names.PAPER_TASK_IDS")
        paper["task"] = paper["task_paper_id"].map(PAPER_TASK_IDS)
    paper["step"] = paper["step"].map(parse_step_label)
    aliases = [paper[paper["task"] == ours].assign(task=alias)
               for alias, ours in PAPER_ROW_ALIASES.items() if alias not in set(paper["task"])]
    return pd.concat([paper, *aliases], ignore_index=True)


def compare_with_paper(cells: pd.DataFrame, paper_ref) -> pd.DataFrame:
    """ours vs paper for every (task, step, variant) both have (variant == the paper's algo)."""
    paper = load_paper_results(paper_ref)
    paper = paper.rename(columns={"algo": "variant", "mean": "paper_mean", "std": "paper_std"})
    ours = cells[cells["n_seeds"] > 0].rename(columns={"mean": "ours_mean", "std": "ours_std",
                                                        "n_seeds": "ours_n_seeds",
                                                        "note": "ours_note"})
    joined = ours.merge(paper[["task", "step", "variant", "paper_mean", "paper_std"]],
                        on=["task", "step", "variant"], how="inner")
    joined["diff"] = joined["ours_mean"] - joined["paper_mean"]
    joined["rel_diff"] = joined["diff"] / joined["paper_mean"].abs().replace(0, np.nan)
    joined["welch_p"] = [_welch_vs_paper(r) for r in joined.itertuples()]
    tested = joined["welch_p"].notna()
    joined["holm_p"] = np.nan
    if tested.any():
        joined.loc[tested, "holm_p"] = stats.holm(joined.loc[tested, "welch_p"].to_numpy())
    joined["differs"] = joined["holm_p"] < PAPER_ALPHA
    return joined[["task", "step", "variant", "ours_mean", "ours_std", "ours_n_seeds",
                   "paper_mean", "paper_std", "diff", "rel_diff", "welch_p", "holm_p",
                   "differs", "ours_note"]]


PAPER_SEEDS = 10     # the paper: "ten random seeds", mean and std of the final 10 trials
PAPER_ALPHA = 0.05   # family-wise over the vs-paper table's cells (Holm)
VS_PAPER_NOTE = (
    "Welch's t-test per cell of our seeds against the paper's mean and std (n = {n}, the std "
    "read as a sample std), Holm-corrected over the table's {m} tested cells: * marks a cell "
    "whose Holm-adjusted p < {alpha:g} (our mean differs from the paper's). Such a test compares "
    "implementation and environment version together: the paper ran Gym v3 / v2 tasks "
    "(mujoco-py), this suite Gymnasium v5 (docs/envs.md lists what changed per task).")


def _welch_vs_paper(r):
    """Welch's two-sided p of our cell against the paper's (mean, std, PAPER_SEEDS); NaN below
    2 seeds. Our std is over seeds with STD_DDOF; Welch takes the sample std (ddof 1)."""
    n = int(r.ours_n_seeds)
    if n < 2 or not np.isfinite(r.ours_std) or not np.isfinite(r.paper_std):
        return np.nan
    std = r.ours_std * np.sqrt(n / (n - 1)) if STD_DDOF == 0 else r.ours_std
    if std == 0 and r.paper_std == 0:
        return np.nan
    return stats.welch_from_stats(r.ours_mean, std, n, r.paper_mean, r.paper_std, PAPER_SEEDS)[1]


def results_table(tidy: pd.DataFrame, steps, variants, tasks, out_prefix, paper_ref=None,
                  ddof: int = STD_DDOF, decimals: int = 0,
                  labels: dict | None = None, expected_seeds=()) -> pd.DataFrame:
    """The paper's Gym results table: rows (task, step), columns variants, cells 'mean ± std'
    over seeds of the evaluation at exactly that step; the best mean per row (as displayed,
    ties included) in bold. A variant with no run on a task: 'missing'; runs that do not reach
    the step: 'n/a (budget B)' / 'n/a (running, at S)' / 'n/a (diverged at S)' (the divergence
    step from run.json) / ...; some seeds only: '(k/m seeds)', m counting expected_seeds (the
    config's seeds) whether or not they have a run.

    Writes out_prefix.md, .tex, .csv (long: RESULT_COLUMNS). With paper_ref (a path or frame
    of tables/paper/gym_results.csv) also out_prefix_vs_paper.md and .csv. Returns the long
    table (and the comparison as `.attrs['vs_paper']`)."""
    steps = [int(s) for s in steps]
    variants, tasks = list(variants), list(tasks)
    cells = results_cells(tidy, steps, variants, tasks, ddof=ddof, decimals=decimals,
                          expected_seeds=expected_seeds)
    prefix = str(out_prefix)
    write_csv(prefix + ".csv", cells)
    write_text(prefix + ".md", _results_markdown(cells, steps, variants, tasks, labels))
    write_text(prefix + ".tex", _results_latex(cells, steps, variants, tasks, labels))
    if paper_ref is not None:
        vs = compare_with_paper(cells, paper_ref)
        write_csv(prefix + "_vs_paper.csv", vs)
        rows = [[r.task, step_label(r.step), display_name(r.variant, labels),
                 f"{_fmt(r.ours_mean, decimals)} ± {_fmt(r.ours_std, decimals)} "
                 f"(n={r.ours_n_seeds}){' *' if r.differs else ''}",
                 f"{_fmt(r.paper_mean, decimals)} ± {_fmt(r.paper_std, decimals)}",
                 f"{r.diff:+.{decimals}f}",
                 f"{100 * r.rel_diff:+.1f}%" if np.isfinite(r.rel_diff) else "n/a"]
                for r in vs.itertuples()]
        if vs.empty:  # a note, not an empty table: which steps each side has
            paper = load_paper_results(paper_ref)
            paper_steps = ", ".join(step_label(x) for x in sorted(set(paper["step"])))
            ours = ", ".join(step_label(x) for x in steps)
            text = (f"No (task, step, variant) is in both our results and the paper's table: "
                    f"the paper reports steps {paper_steps}, this table steps {ours}.\n")
        else:
            note = VS_PAPER_NOTE.format(n=PAPER_SEEDS, m=int(vs["welch_p"].notna().sum()),
                                        alpha=PAPER_ALPHA)
            for row, r in zip(rows, vs.itertuples()):
                row.append("–" if not np.isfinite(r.holm_p) else f"{r.holm_p:.2g}")
            text = markdown_table(["Task", "Step", "Variant", "Ours", "Paper", "Ours - paper",
                                   "Relative", "Holm p"], rows) + "\n" + note + "\n"
        write_text(prefix + "_vs_paper.md", text)
        cells.attrs["vs_paper"] = vs
    return cells


# ---------------------------------------------------------------------------- per-seed table
NEAR_BEST = 0.99  # "first near its best": the first evaluation at >= 99 % of the run's best


def per_seed_table(tidy: pd.DataFrame, out_prefix) -> pd.DataFrame:
    """One row per run (task, variant, seed): status, last step and return, best return and its
    step, and the first step at >= NEAR_BEST of the best (of the best's distance above the
    run's first evaluation, so negative returns work too). Written as OUT_PREFIX.{csv,md}: the
    per-seed numbers a results note quotes, computed rather than read off curves."""
    rows = []
    for (task, variant, seed), run in tidy.groupby(["task", "variant", "seed"], sort=True):
        run = run.sort_values("step")
        steps, returns = run["step"].to_numpy(), run["return"].to_numpy(dtype=float)
        best = int(np.nanargmax(returns))
        bar = returns[0] + NEAR_BEST * (returns[best] - returns[0])
        first = int(steps[np.argmax(returns >= bar)])
        rows.append({"task": task, "variant": variant, "seed": int(seed),
                     "status": run["status"].iloc[-1], "last_step": int(steps[-1]),
                     "last_return": returns[-1], "best_return": returns[best],
                     "best_step": int(steps[best]), "first_near_best_step": first})
    table = pd.DataFrame(rows, columns=["task", "variant", "seed", "status", "last_step",
                                        "last_return", "best_return", "best_step",
                                        "first_near_best_step"])
    write_csv(f"{out_prefix}.csv", table)
    header = ["Task", "Variant", "Seed", "Status", "Last step", "Last return", "Best return",
              "Best at", f"First at >= {NEAR_BEST:.0%} of best"]
    body = [[r.task, r.variant, str(r.seed), r.status, step_label(r.last_step),
             f"{r.last_return:.0f}", f"{r.best_return:.0f}", step_label(r.best_step),
             step_label(r.first_near_best_step)] for r in table.itertuples()]
    note = (f"\nOne row per run. \"First at >= {NEAR_BEST:.0%} of best\": the first evaluation "
            f"whose return is at least the first evaluation's plus {NEAR_BEST:.0%} of the way "
            f"to the run's best.\n")
    write_text(f"{out_prefix}.md", markdown_table(header, body) + note)
    return table


# ----------------------------------------------------------------------------- runtime table
def read_benchmark_tsv(path) -> pd.DataFrame:
    """A snakemake benchmark file (tab-separated: s, h:m:s, max_rss [MiB], ...; 'NA' or '-'
    where not measured)."""
    frame = pd.read_csv(io.BytesIO(read_bytes(path)), sep="\t", na_values=["NA", "-"])
    if "s" not in frame.columns:
        raise RunFileError(f"{path}: not a snakemake benchmark file (no 's' column)")
    if frame.empty:
        raise RunFileError(f"{path}: benchmark file has no rows")
    return frame


def _as_run_json(item) -> tuple[Path, str | None]:
    if isinstance(item, Mapping):
        return Path(item["run_dir"]) / "run.json", item.get("variant")
    path = Path(item)
    return (path / "run.json" if path.is_dir() else path), None


def _number_or_nan(value) -> float:
    return float(value) if isinstance(value, (int, float)) and value is not None else math.nan


def runtime_measurements(records_or_runjsons, benchmark_files=None, problems=None,
                         projection_steps: int = PROJECTION_STEPS) -> pd.DataFrame:
    """One row per variant: measured wall hours, throughput, 2M-step projections, memory."""
    problems = [] if problems is None else problems
    procs = {}
    for item in records_or_runjsons:
        path, variant = _as_run_json(item)
        try:
            run = read_run_json(path)
        except RunFileError as err:
            line = f"SKIPPED {err}"
            log.warning(line)
            problems.append(line)
            continue
        variant = variant or run.get("algo", "unknown")
        members = run.get("seeds_in_process") or [run.get("seed")]
        key = (variant, str(path.parent.parent), tuple(map(str, members)))
        hp = run.get("hyperparams") if isinstance(run.get("hyperparams"), dict) else {}
        procs.setdefault(key, []).append({
            "wall_s": _number_or_nan(run.get("wall_s")),
            "steps_done": _number_or_nan(run.get("steps_done")),
            "updates_per_s": _number_or_nan(run.get("updates_per_s")),
            "start_steps": _number_or_nan(hp.get("start_steps", 0)),
            "peak_rss_mb": _number_or_nan(run.get("peak_rss_mb")),
            "peak_gpu_mb": _number_or_nan(run.get("peak_gpu_mb")),
            "device": str(run.get("device", "")), "status": str(run.get("status", "")),
            "members": len(members), "task": str(run.get("task", "")),
            "widths": measured_at(hp)})
    per_variant = {}
    for (variant, _, _), members in procs.items():
        m = pd.DataFrame(members)
        per_variant.setdefault(variant, []).append({
            "wall_s": m["wall_s"].max(), "steps_done": m["steps_done"].max(),
            "updates_per_s": m["updates_per_s"].mean(), "start_steps": m["start_steps"].max(),
            "peak_rss_mb": m["peak_rss_mb"].max(), "peak_gpu_mb": m["peak_gpu_mb"].max(),
            "device": ",".join(sorted(set(m["device"]))), "members": int(m["members"].iloc[0]),
            "unfinished": int((m["status"] != "finished").sum()),
            "task": ",".join(sorted(set(m["task"]))),
            "widths": "; ".join(sorted(set(m["widths"])))})
    bench = {}
    for variant, paths in (benchmark_files or {}).items():
        paths = [paths] if isinstance(paths, (str, Path)) else list(paths)
        for p in paths:
            try:
                frame = read_benchmark_tsv(p)
            except (RunFileError, OSError, pd.errors.ParserError,
                    pd.errors.EmptyDataError) as err:
                line = f"SKIPPED {p}: {err}" if not isinstance(err, RunFileError) else \
                    f"SKIPPED {err}"
                log.warning(line)
                problems.append(line)
                continue
            bench.setdefault(variant, []).append(frame)
    rows = []
    for variant in sorted(set(per_variant) | set(bench), key=algo_sort_key):
        p = pd.DataFrame(per_variant.get(variant, []))
        row = {"variant": variant}
        if not p.empty:
            steps_per_s = (p["steps_done"] / p["wall_s"]).replace([np.inf], np.nan)
            update_steps = (projection_steps - p["start_steps"]).clip(lower=0)
            gpu = p["peak_gpu_mb"].dropna()
            row.update({
                "task": ",".join(sorted(set(",".join(p["task"]).split(",")))),
                "processes": len(p), "members_per_process": int(p["members"].max()),
                "unfinished_runs": int(p["unfinished"].sum()),
                "device": ",".join(sorted(set(p["device"]))),
                "measured_at": "; ".join(sorted(set(p["widths"]))),
                "steps_done": float(p["steps_done"].mean()),
                "wall_h": float(p["wall_s"].mean() / 3600),
                "steps_per_s": float(steps_per_s.mean()),
                "projected_h_from_steps": float((projection_steps / steps_per_s).mean() / 3600),
                "updates_per_s": float(p["updates_per_s"].mean()),
                "projected_update_h_from_updates":
                    float((update_steps / p["updates_per_s"]).mean() / 3600),
                "peak_mem_mb": float(gpu.max()) if not gpu.empty else float(p["peak_rss_mb"].max()),
                "peak_mem_kind": "GPU" if not gpu.empty else "RSS (CPU)",
            })
        if variant in bench:
            b = pd.concat(bench[variant], ignore_index=True)
            row["benchmark_wall_h"] = float(b["s"].mean() / 3600)
            if "max_rss" in b.columns and b["max_rss"].notna().any():
                row["benchmark_max_rss_mb"] = float(b["max_rss"].max())
        rows.append(row)
    columns = ["variant", "task", "processes", "members_per_process", "unfinished_runs", "device",
               "measured_at",
               "steps_done", "wall_h", "benchmark_wall_h", "steps_per_s",
               "projected_h_from_steps", "updates_per_s", "projected_update_h_from_updates",
               "peak_mem_mb", "peak_mem_kind", "benchmark_max_rss_mb"]
    return pd.DataFrame(rows, columns=columns)


# the paper's widths (Table all_hyper): hidden 256 (BAC 512), Q-CVAE 750, batch 256 (BAC 512)
PAPER_WIDTHS = {"hidden": 256, "cvae_hidden": 750, "batch_size": 256}
PAPER_WIDTHS_BAC = {"hidden": 512, "batch_size": 512}


def measured_at(hp: dict) -> str:
    """'hidden 64, cvae_hidden 64, batch 128 (not the paper's)' from a run's hyperparameters:
    the widths and batch a runtime was measured at, flagged when they are not the paper's."""
    keys = [k for k in ("hidden", "cvae_hidden", "batch_size") if k in hp]
    if not keys:
        return "?"
    paper = PAPER_WIDTHS_BAC if hp.get("bee_lambda") is not None else PAPER_WIDTHS
    text = ", ".join(f"{'batch' if k == 'batch_size' else k} {hp[k]}" for k in keys)
    same = all(hp[k] == paper.get(k, hp[k]) for k in keys)
    return text + ("" if same else " (not the paper's)")


def paper_width_projection(table: pd.DataFrame, speeds_path, projection_steps) -> pd.Series:
    """Hours of `projection_steps` steps' updates at the paper's widths, from the measured update
    speeds of benchmarks/update_speed.py (benchmarks/measured/update_speed_halfcheetah.json:
    paper widths, HalfCheetah shapes, one CPU thread), for each variant that is a built-in
    algorithm; the paper's start_steps are not updates."""
    from algorithms import registry

    try:
        results = json.loads(Path(speeds_path).read_text())["results"]
    except (OSError, ValueError, KeyError):
        return pd.Series(math.nan, index=table.index)
    out = []
    for variant in table["variant"]:
        speed = results.get(variant, {}).get("updates_per_s_cpu")
        if not speed or variant not in registry.ALGORITHMS:
            out.append(math.nan)
            continue
        start = registry.defaults(variant)["start_steps"][0]
        out.append((projection_steps - start) / speed / 3600)
    return pd.Series(out, index=table.index)


def runtime_table(records_or_runjsons, benchmark_files, out_prefix, paper_ref,
                  projection_steps: int = PROJECTION_STEPS, labels: dict | None = None,
                  problems: list | None = None, paper_width_speeds=None) -> pd.DataFrame:
    """The paper's runtime/memory table (Table tab:consumer_time) for our runs, the paper's
    numbers beside ours.

    records_or_runjsons: records (dicts with run_dir, variant) or paths of run.json files (or
    of their seed folders; the variant is then run.json's algo). benchmark_files: {variant:
    path or [paths]} of snakemake benchmark TSVs, or None. paper_ref: tables/paper/runtime.csv
    (algo, gpu_mb, runtime_h) as a path or frame, or None.

    Rows per variant: measured wall hours (run.json wall_s of the process, and the benchmark's
    s), throughput, PROJECTED hours for `projection_steps` steps (from steps_done / wall_s:
    whole loop incl. environment and evaluation; and update-only hours from updates_per_s),
    peak memory (peak_gpu_mb when measured, else peak_rss_mb labelled 'RSS (CPU)').
    A process may train several seeds at once (docs/design.md): its wall time covers all of
    them (column members_per_process). Writes out_prefix.md, .tex, .csv; returns the table."""
    problems = [] if problems is None else problems
    table = runtime_measurements(records_or_runjsons, benchmark_files, problems,
                                 projection_steps)
    if paper_ref is not None:
        paper = _read_table(paper_ref).rename(columns={"algo": "variant", "gpu_mb": "paper_gpu_mb",
                                                       "runtime_h": "paper_runtime_h"})
        table = table.merge(paper[["variant", "paper_gpu_mb", "paper_runtime_h"]], on="variant",
                            how="left")
    else:
        table["paper_gpu_mb"] = math.nan
        table["paper_runtime_h"] = math.nan
    table["projected_update_h_paper_widths"] = (
        paper_width_projection(table, paper_width_speeds, projection_steps)
        if paper_width_speeds is not None and len(table) else math.nan)
    prefix = str(out_prefix)
    write_csv(prefix + ".csv", table)

    proj = step_label(projection_steps)
    spec = [
        ("Device", lambda r: str(r.get("device", "")) or "-"),
        ("Seeds per process", lambda r: _int_or_dash(r.get("members_per_process"))),
        ("Measured at (widths, batch)", lambda r: str(r.get("measured_at") or "-")),
        ("Steps done", lambda r: _int_or_dash(r.get("steps_done"))),
        ("Wall-clock (run.json) [h]", lambda r: _float_or_dash(r.get("wall_h"), 2)),
        ("Wall-clock (snakemake benchmark) [h]",
         lambda r: _float_or_dash(r.get("benchmark_wall_h"), 2)),
        (f"Projected {proj} steps, from steps/s [h]",
         lambda r: _float_or_dash(r.get("projected_h_from_steps"), 1)),
        (f"Projected {proj} updates only, from updates/s [h]",
         lambda r: _float_or_dash(r.get("projected_update_h_from_updates"), 1)),
        (f"Projected {proj} updates at the paper's widths, from the measured benchmark "
         "(1 CPU thread) [h]",
         lambda r: _float_or_dash(r.get("projected_update_h_paper_widths"), 1)),
        ("Peak memory [MB]", lambda r: _mem(r)),
        ("Benchmark max RSS [MB]", lambda r: _float_or_dash(r.get("benchmark_max_rss_mb"), 0)),
        ("Paper: GPU [MB] (RTX 3090)", lambda r: _float_or_dash(r.get("paper_gpu_mb"), 0)),
        (f"Paper: runtime {proj} steps [h]", lambda r: _float_or_dash(r.get("paper_runtime_h"), 1)),
    ]
    records = table.to_dict("records")
    header = ["Quantity"] + [display_name(r["variant"], labels) for r in records]
    rows = [[name] + [fn(r) for r in records] for name, fn in spec]
    note = (f"\nProjected rows are extrapolations to {projection_steps} steps, not measurements, "
            "at the widths and batch they were measured at (row 'Measured at'; a projection "
            "from runs narrower than the paper's understates the paper's cost). "
            "A process trains 'Seeds per process' seeds at once; its wall-clock covers all of "
            "them. Peak memory is the GPU peak (torch max allocated) where a GPU was used, "
            "else the process's peak RSS, marked 'RSS (CPU)'.\n")
    if problems:
        note += "\nSkipped inputs:\n" + "".join(f"- {p}\n" for p in problems)
    write_text(prefix + ".md", markdown_table(header, rows) + note)
    lines = [r"\begin{tabular}{l" + "c" * len(records) + "}", r"\toprule",
             " & ".join(latex_escape(h) for h in header) + r" \\", r"\midrule"]
    lines += [" & ".join(latex_escape(c) for c in row) + r" \\" for row in rows]
    lines += [r"\bottomrule", r"\end{tabular}"]
    write_text(prefix + ".tex", "\n".join(lines) + "\n")
    table.attrs["problems"] = list(problems)
    return table


def _int_or_dash(v) -> str:
    return str(int(v)) if v is not None and np.isfinite(v) else "-"


def _float_or_dash(v, decimals) -> str:
    return f"{v:.{decimals}f}" if v is not None and np.isfinite(v) else "-"


def _mem(r) -> str:
    v = r.get("peak_mem_mb")
    if v is None or not np.isfinite(v):
        return "-"
    return f"{v:.0f} ({r.get('peak_mem_kind')})"


# ---------------------------------------------------------------------- hyperparameter table
def format_hyperparameter(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if value != 0 and abs(value) < 1e-2:  # 3e-4, 5e-3 (the paper: 3 * 10^-4)
            mantissa, exponent = f"{value:e}".split("e")
            return f"{mantissa.rstrip('0').rstrip('.')}e{int(exponent)}"
        return f"{value:.1f}" if value.is_integer() else f"{value:g}"
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(format_hyperparameter(v) for v in value) + "]"
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True)
    return "None" if value is None else str(value)


def hyperparameter_table(registry_defaults, out_prefix, labels: dict | None = None) -> pd.DataFrame:
    """Table all_hyper generated from the algorithm registry: registry_defaults is
    {algo: {key: (value, doc[, valid range or set])}}. Rows = hyperparameter keys (first-seen order over the
    algorithms in the paper's order), columns = algorithms, '-' where an algorithm lacks the
    key; `description` is the first doc string found for the key.
    Writes out_prefix.md, .tex, .csv (wide, as displayed); returns the frame."""
    algos = sorted(registry_defaults, key=algo_sort_key)
    from algorithms.registry import constraint_text

    keys, docs, ranges = [], {}, {}
    for algo in algos:
        for key, entry in registry_defaults[algo].items():
            if key not in docs:
                keys.append(key)
                docs[key] = str(entry[1]) if isinstance(entry, (tuple, list)) and len(entry) > 1 \
                    else ""
                ranges[key] = constraint_text(entry[2]) if isinstance(entry, (tuple, list)) \
                    and len(entry) > 2 else ""
    rows = []
    for key in keys:
        row = {"hyperparameter": key, "description": docs[key], "valid": ranges[key]}
        for algo in algos:
            entry = registry_defaults[algo].get(key)
            if entry is None:
                row[algo] = "-"
            else:
                value = entry[0] if isinstance(entry, (tuple, list)) else entry
                row[algo] = format_hyperparameter(value)
        rows.append(row)
    frame = pd.DataFrame(rows, columns=["hyperparameter", "description", "valid"] + algos)
    prefix = str(out_prefix)
    write_csv(prefix + ".csv", frame)
    header = ["Hyper-parameter"] + [display_name(a, labels) for a in algos] + ["Valid",
                                                                              "Description"]
    table_rows = [[r["hyperparameter"]] + [r[a] for a in algos] + [r["valid"], r["description"]]
                  for r in rows]
    write_text(prefix + ".md", markdown_table(header, table_rows))
    lines = [r"\begin{tabular}{l" + "c" * len(algos) + "}", r"\toprule",
             " & ".join([r"\bf{Hyper-parameter}"]
                        + [rf"\bf{{{latex_escape(display_name(a, labels))}}}" for a in algos])
             + r" \\", r"\midrule"]
    lines += [" & ".join([latex_escape(r["hyperparameter"])] + [latex_escape(r[a]) for a in algos])
              + r" \\" for r in rows]
    lines += [r"\bottomrule", r"\end{tabular}"]
    write_text(prefix + ".tex", "\n".join(lines) + "\n")
    return frame
