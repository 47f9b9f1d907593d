"""The paper's headline gain put to the test (table kind `gains`; studies/first_column/README.md).

The paper: "compared with the vanilla TD3 algorithm, EBP has an average performance gain of
51.2%, 19.5%, and 26.0% at 200K, 1M, and 2M timesteps", i.e. 100 * (mean over the Gym tasks of
EBP / TD3 - 1) from its results table (mean over 10 seeds per cell). Three tables, one function
each, from the experiment's tidy table and the transcribed paper table:

- `baseline_vs_paper`: per task, our baseline (TD3) at the step against the paper's: our mean with
  a t-interval over our seeds, the paper's mean +- std over 10, Welch's test from the paper's
  summary statistics, Holm over the tasks; each task's environment-version change beside it
  (the paper ran Gym v3 / v2 via mujoco-py, the suite runs v5: docs/envs.md), and outside
  references for the same number where given.
- `gain_three_ways`: the average gain (a) the paper's EBP over the paper's TD3 (a check of the
  published figure), (b) the paper's EBP over our TD3 (how much survives a TD3 that learns as
  TD3 learns here), (c) our EBP over our TD3 on the tasks where both ran; each with an interval.
- `target_above_baseline`: the per-task claim "EBP above TD3 at the step" as a verdict, with the
  suite's minimum of evidence.

Intervals: the delta-method t of analysis.stats.gain_interval (per task var(r) = r^2 (s_x^2 /
(n_x m_x^2) + s_y^2 / (n_y m_y^2)), Welch-Satterthwaite degrees of freedom) computed from
summary statistics, so the paper's cells (mean, std, n = 10) and ours (per-seed values) enter
the same formula; for (a) also a parametric bootstrap (normal cells, n = 10). Every interval
states its n and its method.
"""
from __future__ import annotations

import math

import numpy as np
import pandas as pd
from scipy import stats as st

from . import stats
from .claims import required_seeds, seeds_text
from .tables import load_paper_results, markdown_table

PAPER_N = 10  # the paper's seeds per cell (its results table: mean and std over 10 runs)


# ------------------------------------------------------------------------------ inputs
def per_seed_at(tidy: pd.DataFrame, variant: str, task: str, step: int) -> np.ndarray:
    """Our finite returns of `variant` on `task` at exactly `step`, one per seed."""
    rows = tidy[(tidy["variant"] == variant) & (tidy["task"] == task) & (tidy["step"] == step)]
    values = rows.groupby("seed")["return"].first().astype(float).to_numpy()
    return values[np.isfinite(values)]


def paper_cell(paper: pd.DataFrame, algo: str, task: str, step: int):
    """(mean, std) of the paper's cell, or None."""
    row = paper[(paper["algo"] == algo) & (paper["task"] == task) & (paper["step"] == step)]
    if row.empty:
        return None
    return float(row["mean"].iloc[0]), float(row["std"].iloc[0])


def outside_sources(outside, step):
    """(source, its rows) of the outside references usable at `step`: only numbers that are the
    evaluation at this step over several seeds (not a maximum over training, not returns of
    exploring episodes: the CSV's at_step column)."""
    usable = outside["at_step"].astype(bool) if "at_step" in outside else True
    at = outside[(outside["step"] == step) & (outside["n_seeds"] > 1) & usable]
    return at.groupby("source", sort=True)


def outside_ref(refs, task):
    """The source's row for one of our task ids (the CSV names tasks without the version)."""
    ref = refs[refs["task"] == task.split("-")[0]]
    return None if ref.empty else ref.iloc[0]


def summary(values) -> tuple[float, float, int]:
    x = np.asarray(values, dtype=float)
    return float(x.mean()), float(x.std(ddof=1)) if len(x) > 1 else math.nan, len(x)


# ------------------------------------------------------------------------------ statistics
def gain_from_summaries(cells, confidence=stats.CONFIDENCE) -> stats.Interval:
    """100 * (mean over tasks of m_x / m_y - 1), %, from cells [((m_x, s_x, n_x), (m_y, s_y,
    n_y))], one per task: the delta-method t of stats.gain_interval on summary statistics."""
    t = len(cells)
    ratios, comps = [], []
    for (mx, sx, nx), (my, sy, ny) in cells:
        r = mx / my
        ratios.append(r)
        for m, s, n in ((mx, sx, nx), (my, sy, ny)):
            comps.append(((100 * r / t) ** 2 * s ** 2 / (n * m ** 2), n - 1) if n > 1
                         else (math.nan, 0))
    var = np.array([c[0] for c in comps])
    dfs = np.array([c[1] for c in comps], dtype=float)
    est = float(100 * (np.mean(ratios) - 1))
    n_min = min(min(c[0][2], c[1][2]) for c in cells)
    method = "delta-method t (stratified)"
    if not np.all(np.isfinite(var)) or np.any(dfs < 1):
        return stats.Interval(est, math.nan, math.nan, math.nan, math.nan, n_min, method)
    total = var.sum()
    if total == 0:  # no spread in any cell: the gain is exact (df would be 0/0)
        return stats.Interval(est, est, est, 0.0, math.inf, n_min, method)
    df = total ** 2 / np.sum(var ** 2 / dfs)
    half = st.t.ppf(0.5 + confidence / 2, df) * math.sqrt(total)
    return stats.Interval(est, est - half, est + half, math.sqrt(total), float(df), n_min, method)


def gain_parametric_bootstrap(cells, reps=20000, seed=0, confidence=stats.CONFIDENCE):
    """The same gain with a percentile interval from normal cells N(m, s) of n seeds each,
    resampled `reps` times (the paper gives only means and stds)."""
    rng = np.random.default_rng(seed)
    ratios = np.zeros(reps)
    for (mx, sx, nx), (my, sy, ny) in cells:
        x = rng.normal(mx, sx, size=(reps, nx)).mean(axis=1)
        y = rng.normal(my, sy, size=(reps, ny)).mean(axis=1)
        ratios += x / y
    gains = 100 * (ratios / len(cells) - 1)
    lo, hi = np.quantile(gains, [0.5 - confidence / 2, 0.5 + confidence / 2])
    est = 100 * (np.mean([mx / my for (mx, _, _), (my, _, _) in cells]) - 1)
    n_min = min(min(c[0][2], c[1][2]) for c in cells)
    return stats.Interval(float(est), float(lo), float(hi), float(np.std(gains)), math.nan,
                          n_min, f"parametric bootstrap (normal cells, {reps} resamples)")


def fmt(value, decimals=0) -> str:
    return "n/a" if value is None or not np.isfinite(value) else f"{value:.{decimals}f}"


def _count(value) -> str:
    """A seed count, or 'n/a' where no count decides (no effect in the paper's cells)."""
    return "n/a" if value is None or not np.isfinite(value) else str(int(value))


# ------------------------------------------------------------------------------ tables
def baseline_vs_paper(tidy, paper, tasks, step, baseline="td3", versions=None, outside=None,
                      min_seeds=5) -> pd.DataFrame:
    """Per task: ours (mean, t-interval, n) against the paper's (mean, std, n = 10), Welch's
    p from the paper's summary statistics and Holm's adjusted p over the tasks tested."""
    rows = []
    for task in tasks:
        ours = per_seed_at(tidy, baseline, task, step)
        cell = paper_cell(paper, baseline, task, step)
        row = {"task": task, "step": step, "variant": baseline, "ours_n": len(ours),
               "ours_mean": math.nan, "ours_low": math.nan, "ours_high": math.nan,
               "paper_mean": cell[0] if cell else math.nan,
               "paper_std": cell[1] if cell else math.nan, "paper_n": PAPER_N,
               "welch_t": math.nan, "welch_p": math.nan}
        if len(ours):
            iv = stats.mean_interval([ours])
            row.update(ours_mean=iv.estimate, ours_low=iv.low, ours_high=iv.high)
        # no spread on either side (InvertedPendulum: every seed at the 1000 cap): Welch's t is
        # 0/0, so the verdict compares the two values themselves
        row["no_spread"] = bool(cell and cell[1] == 0 and _without_spread(ours))
        if cell and len(ours) > 1 and not row["no_spread"]:
            t, p, _ = stats.welch_against_stats(ours, cell[0], cell[1], PAPER_N)
            row.update(welch_t=t, welch_p=p)
        row["version_change"] = (versions or {}).get(task, "")
        row["outside"] = "; ".join(
            f"{r['source']} ({r['env_version']}): {r['mean']:.0f} ± {r['std']:.0f} (n={r['n_seeds']})"
            for _, r in (outside[(outside["task"] == task.split("-")[0])
                                 & (outside["step"] == step)].iterrows()
                         if outside is not None else []))
        rows.append(row)
    out = pd.DataFrame(rows)
    tested = out["welch_p"].notna() & (out["ours_n"] >= min_seeds)
    out["holm_p"] = math.nan
    if tested.any():
        out.loc[tested, "holm_p"] = stats.holm(out.loc[tested, "welch_p"].to_numpy())
    out["verdict"] = [_paper_verdict(r, min_seeds) for _, r in out.iterrows()]
    return out


def paper_vs_outside(paper, outside, tasks, step, baseline="td3") -> pd.DataFrame:
    """Per outside source and task: the paper's baseline cell against the source's (both summary
    statistics: Welch), Holm over each source's tasks. Is the paper's TD3 a TD3 as others ran
    it? (No implementation of ours in it: the outside sources ran the paper's v3 / v2 tasks.)"""
    rows = []
    for source, refs in outside_sources(outside, step):
        part = []
        for task in tasks:
            r, cell = outside_ref(refs, task), paper_cell(paper, baseline, task, step)
            if r is None or not cell:
                continue
            t, p, _ = (stats.welch_from_stats(cell[0], cell[1], PAPER_N, float(r["mean"]),
                                              float(r["std"]), int(r["n_seeds"]))
                       if cell[1] > 0 or r["std"] > 0 else (math.nan, math.nan, math.nan))
            part.append({"source": source, "env_version": r["env_version"], "task": task,
                         "step": step, "paper_mean": cell[0], "paper_std": cell[1],
                         "outside_mean": float(r["mean"]), "outside_std": float(r["std"]),
                         "outside_n": int(r["n_seeds"]), "welch_p": p})
        frame = pd.DataFrame(part)
        if not frame.empty:
            ok = frame["welch_p"].notna()
            frame["holm_p"] = math.nan
            frame.loc[ok, "holm_p"] = stats.holm(frame.loc[ok, "welch_p"].to_numpy())
            frame["paper_is"] = [("lower" if r["paper_mean"] < r["outside_mean"] else "higher")
                                 if r["holm_p"] <= 0.05 else "consistent"
                                 for _, r in frame.iterrows()]
            rows.append(frame)
    return pd.concat(rows, ignore_index=True) if rows else pd.DataFrame()


def _without_spread(values) -> bool:
    """Two or more per-seed values, all one value: an interval of width 0, a Welch t of 0/0
    where the other side has none either."""
    return len(values) > 1 and np.ptp(values) == 0


def _paper_verdict(row, min_seeds) -> str:
    if row["ours_n"] == 0:
        return "not run"
    if not np.isfinite(row["paper_mean"]):
        return "no paper cell"
    if row["ours_n"] < min_seeds:
        return f"inconclusive ({seeds_text(row['ours_n'])} < {min_seeds})"
    if row.get("no_spread"):
        if abs(row["ours_mean"] - row["paper_mean"]) <= 0.5:  # the paper's cells are rounded
            return "the same value (no spread on either side)"
        side = "higher" if row["ours_mean"] > row["paper_mean"] else "lower"
        return f"ours {side} (no spread on either side)"
    if row["holm_p"] <= 0.05:
        return "ours higher" if row["ours_mean"] > row["paper_mean"] else "ours lower"
    return "consistent"


def gain_three_ways(tidy, paper, tasks, step, target="ebp", baseline="td3",
                    reps=20000, outside=None, min_seeds=5) -> pd.DataFrame:
    """The average gain of target over baseline at `step`, three ways (module docstring), and,
    given outside references of the baseline (mean, std, n_seeds per task and step), the
    paper's target over each outside source's baseline on the tasks it has (a ratio needs a
    positive baseline mean: tasks where it is not are left out and named)."""
    rows = []

    def add(way, cells, used, method_cells):
        if not cells:
            rows.append({"way": way, "step": step, "tasks": "", "n_tasks": 0, "gain": math.nan,
                         "low": math.nan, "high": math.nan, "n": 0, "method": "",
                         "cells": "no task has both", "evidence": "not run"})
            return
        need = required_seeds("average_gain", len(used), min_seeds)
        for iv in ([gain_from_summaries(cells)] +
                   ([gain_parametric_bootstrap(cells, reps)] if way.startswith("a)") else [])):
            rows.append({"way": way, "step": step, "tasks": " ".join(used), "n_tasks": len(used),
                         "gain": iv.estimate, "low": iv.low, "high": iv.high, "n": iv.n,
                         "method": iv.method, "cells": method_cells,
                         "evidence": "enough" if iv.n >= need else
                         f"too few seeds ({seeds_text(iv.n)} < {need} for {len(used)} tasks)"})

    a, b, c = [], [], []
    used_a, used_b, used_c = [], [], []
    for task in tasks:
        p_t, p_b = paper_cell(paper, target, task, step), paper_cell(paper, baseline, task, step)
        ours_b, ours_t = (per_seed_at(tidy, baseline, task, step),
                          per_seed_at(tidy, target, task, step))
        if p_t and p_b:
            a.append(((*p_t, PAPER_N), (*p_b, PAPER_N)))
            used_a.append(task)
        if p_t and len(ours_b) > 1:
            b.append(((*p_t, PAPER_N), summary(ours_b)))
            used_b.append(task)
        if len(ours_t) > 1 and len(ours_b) > 1:
            c.append((summary(ours_t), summary(ours_b)))
            used_c.append(task)
    add("a) paper EBP / paper TD3", a, used_a, "paper: mean, std, n = 10 per cell")
    add("b) paper EBP / our TD3", b, used_b, "paper EBP (n = 10) over our per-seed TD3")
    # b) again on the tasks that have the minimum of seeds, while others have fewer (runs still
    # coming in): which tasks enter is fixed by how many seeds ran, never by their values
    full = [(task, cell) for task, cell in zip(used_b, b) if cell[1][2] >= min_seeds]
    if full and len(full) < len(b):
        used = [t for t, _ in full]
        add(f"b) paper EBP / our TD3, the tasks with {min_seeds}+ seeds", [c for _, c in full],
            used, "paper EBP (n = 10) over our per-seed TD3; "
            + own_gain_note(paper, target, baseline, used, step))
    # beside c) the paper's own gain, where the paper has every one of its tasks
    add("c) our EBP / our TD3", c, used_c, "our per-seed values, both variants" + (
        "; " + own_gain_note(paper, target, baseline, used_c, step)
        if used_c and set(used_c) <= set(used_a) else ""))
    if outside is not None:
        for source, refs in outside_sources(outside, step):
            cells, used, dropped = [], [], []
            for task in tasks:
                r, p_t = outside_ref(refs, task), paper_cell(paper, target, task, step)
                if r is None or not p_t:
                    continue
                if r["mean"] <= 0:
                    dropped.append(task)
                    continue
                cells.append(((*p_t, PAPER_N), (float(r["mean"]), float(r["std"]),
                                                int(r["n_seeds"]))))
                used.append(task)
            note = (f"paper EBP (n = 10) over {source} ({refs['env_version'].iloc[0]}); "
                    + own_gain_note(paper, target, baseline, used, step)) + (
                f"; left out (baseline mean <= 0): {' '.join(dropped)}" if dropped else "")
            add(f"b') paper EBP / outside TD3: {source}", cells, used, note)
    return pd.DataFrame(rows)


def own_gain_note(paper, target, baseline, tasks, step) -> str:
    """The words that set the paper's own gain beside a reading on the same tasks."""
    own = own_gain(paper, target, baseline, tasks, step)
    return f"the paper's own gain on the same tasks: {fmt(own, 1)} %"


def own_gain(paper, target, baseline, tasks, step) -> float:
    """The paper's own average gain of target over baseline on these tasks (nan for none)."""
    if not tasks:
        return math.nan
    return gain_from_summaries([((*paper_cell(paper, target, t, step), PAPER_N),
                                 (*paper_cell(paper, baseline, t, step), PAPER_N))
                                for t in tasks]).estimate


def target_above_baseline(tidy, tasks, step, target="ebp", baseline="td3", min_seeds=5,
                          paper=None) -> pd.DataFrame:
    """Per task: mean(target) - mean(baseline) at `step` with Welch's t-interval (seeds
    independent, nothing paired), the verdict with the minimum of evidence, and the seeds per
    variant for 80% power at the paper's effect (its Cohen's d from the paper's cells)."""
    rows = []
    for task in tasks:
        x, y = per_seed_at(tidy, target, task, step), per_seed_at(tidy, baseline, task, step)
        n = min(len(x), len(y))
        row = {"task": task, "step": step, "target_n": len(x), "baseline_n": len(y),
               "difference": math.nan, "low": math.nan, "high": math.nan,
               "method": "Welch t (independent seeds)", "seeds_for_80pct_power": None}
        no_spread = _without_spread(x) and _without_spread(y)
        if len(x) > 1 and len(y) > 1:
            iv = stats.difference_interval([x], [y])
            row.update(difference=iv.estimate, low=iv.low, high=iv.high)
        if paper is not None:
            p_t, p_b = paper_cell(paper, target, task, step), paper_cell(paper, baseline, task, step)
            if p_t and p_b:
                row["seeds_for_80pct_power"] = stats.seeds_for_power(
                    stats.cohens_d(p_t[0], p_t[1], p_b[0], p_b[1]))
        need = required_seeds("late_slope_gap", 1, min_seeds)  # a Welch difference, one task
        if n == 0:
            row["verdict"] = "not run"
        elif n < need:
            row["verdict"] = f"inconclusive ({seeds_text(n)} < {need})"
        elif no_spread:  # a zero-width interval: every seed of each at one value
            row["verdict"] = ("no difference" if row["difference"] == 0 else
                              "supported" if row["difference"] > 0 else "contradicted") \
                + " (no spread on either side)"
        elif row["low"] > 0:
            row["verdict"] = "supported"
        elif row["high"] < 0:
            row["verdict"] = "contradicted"
        else:
            row["verdict"] = "inconclusive (interval contains 0)"
        rows.append(row)
    return pd.DataFrame(rows)


def baseline_vs_paper_lines(vs, baseline="td3", min_seeds=5) -> list[str]:
    """The markdown of a baseline_vs_paper frame: its heading and table."""
    return [f"### Our {baseline} against the paper's (Welch from the paper's mean, std, n = "
            f"{PAPER_N}; Holm over the tasks with >= {min_seeds} seeds)", "", markdown_table(
                ["task", "ours mean [t 95%]", "n", "paper mean ± std (n=10)", "Welch p",
                 "Holm p", "verdict", "the paper's version -> ours", "outside references"],
                [[r["task"], f"{fmt(r['ours_mean'])} [{fmt(r['ours_low'])}, "
                  f"{fmt(r['ours_high'])}]", str(r["ours_n"]),
                  f"{fmt(r['paper_mean'])} ± {fmt(r['paper_std'])}", fmt(r["welch_p"], 3),
                  fmt(r["holm_p"], 3), r["verdict"], r["version_change"], r["outside"]]
                 for _, r in vs.iterrows()])]


# ------------------------------------------------------------------------------ the table kind
def gains_table(tidy, paper_ref, tasks, steps, out_prefix, target="ebp", baseline="td3",
                versions=None, outside=None, min_seeds=5, reps=20000) -> dict:
    """Writes OUT_PREFIX.md (the three tables per step), OUT_PREFIX.csv (the gain three ways)
    and OUT_PREFIX_{vs_paper,verdict}.csv; returns the three frames concatenated over steps."""
    paper = load_paper_results(paper_ref)
    parts = {"vs_paper": [], "gain": [], "verdict": []}
    lines = [f"# {target} over {baseline}: the paper's headline gain put to the test", "",
             "The paper ran Gym v3 / v2 through mujoco-py, this suite Gymnasium v5: a "
             "comparison with the paper's numbers compares implementation and environment "
             "version together (each task's change: docs/envs.md). Intervals: 95 %, their n "
             "and method stated; nothing is paired (our variants share only seed numbers).", ""]
    for step in steps:
        vs = baseline_vs_paper(tidy, paper, tasks, step, baseline, versions, outside, min_seeds)
        gain = gain_three_ways(tidy, paper, tasks, step, target, baseline, reps, outside,
                               min_seeds)
        verdict = target_above_baseline(tidy, tasks, step, target, baseline, min_seeds, paper)
        parts["vs_paper"].append(vs)
        parts["gain"].append(gain)
        parts["verdict"].append(verdict)
        lines += [f"## Step {step}", ""] + baseline_vs_paper_lines(vs, baseline, min_seeds)
        lines += ["", f"### The average gain of {target} over {baseline}, % (the paper: "
                  "51.2 at 200K, 19.5 at 1M, 26.0 at 2M)", ""]
        lines.append(markdown_table(
            ["way", "gain [95%]", "tasks", "min n per cell", "evidence", "method", "cells"],
            [[r["way"], f"{fmt(r['gain'], 1)} [{fmt(r['low'], 1)}, {fmt(r['high'], 1)}]",
              f"{r['n_tasks']}: {r['tasks']}" if r["n_tasks"] else "none", str(r["n"]),
              r["evidence"], r["method"], r["cells"]] for _, r in gain.iterrows()]))
        lines += ["", f"### {target} above {baseline} per task (Welch t; minimum: "
                  f"{required_seeds('late_slope_gap', 1, min_seeds)} seeds per variant, "
                  "docs/claims.md)", ""]
        lines.append(markdown_table(
            ["task", "difference [95%]", "n", "verdict", "seeds for 80% power at the paper's "
             "effect"],
            [[r["task"], f"{fmt(r['difference'])} [{fmt(r['low'])}, {fmt(r['high'])}]",
              f"{r['target_n']} vs {r['baseline_n']}", r["verdict"],
              _count(r["seeds_for_80pct_power"])] for _, r in verdict.iterrows()]))
        if outside is not None:
            others = paper_vs_outside(paper, outside, tasks, step, baseline)
            if not others.empty:
                lines += [f"### The paper's {baseline} against outside {baseline} runs at step "
                          f"{step} (Welch from both sides' summary statistics, Holm over each "
                          "source's tasks; the outside runs used the paper's own v3 / v2 tasks "
                          "or older)", ""]
                lines.append(markdown_table(
                    ["source", "task", "paper mean ± std (n=10)", "outside mean ± std (n)",
                     "Welch p", "Holm p", "the paper's is"],
                    [[r["source"], r["task"], f"{fmt(r['paper_mean'])} ± {fmt(r['paper_std'])}",
                      f"{fmt(r['outside_mean'])} ± {fmt(r['outside_std'])} ({r['outside_n']})",
                      fmt(r["welch_p"], 3), fmt(r["holm_p"], 3), r["paper_is"]]
                     for _, r in others.iterrows()]))
                lines.append("")
        lines.append("")
    frames = {k: pd.concat(v, ignore_index=True) for k, v in parts.items()}
    from .io import write_text
    write_text(f"{out_prefix}.md", "\n".join(lines) + "\n")
    for key, frame in frames.items():
        suffix = "" if key == "gain" else f"_{key}"
        write_text(f"{out_prefix}{suffix}.csv", frame.to_csv(index=False))
    return frames
