"""EBP's mechanism in one table (table kind `mechanism`, studies/ebp_mechanism/README.md): per (task,
variant), does the Q-CVAE's anchor beat the actor, is its latent alive, what does the variant
return, and what does an update cost. Every number is a mean over seeds with a 95% t-interval
over seeds (analysis/stats.py; n = the row's seeds) where it says [CI].

Columns (the diagnostics are docs/ebp.md's):
- q_gap: q_cvae_max - q_actor, each run's mean over all its diagnostics rows, then over seeds;
- q_gap_late: the same over the run's last quarter of rows;
- rows_gap_above_0: fraction of a run's diagnostics rows with q_gap > 0 ("consistently");
- anchor_beats_actor: each run's mean of the per-state fraction;
- kl_active_dims_late, cvae_kl_late, support_action_std_late: means over the last quarter;
- g_late: Eq. (margin_cos)'s gradient correction over the last quarter (0: J_Q's and J_Sup's
  gradients agree; above 1 - m: they conflict, and the pull towards the anchor is strengthened);
- anchor_actor_dist_late: the anchor's distance from pi(s) in action units, last quarter;
- final_return: the return at the last evaluation common to the variant's runs;
- ms_per_update: 1000 / run.json's updates_per_s (finished runs; the CPU may be shared).
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd

from . import stats
from .claims import MIN_SEEDS, late_rows, required_seeds, seeds_text
from .io import read_bytes
from .names import QCVAE_ALGOS
from .tables import markdown_table

CI_COLUMNS = ("q_gap", "q_gap_late", "anchor_beats_actor", "final_return")


def per_run(diagnostics: pd.DataFrame, tidy: pd.DataFrame) -> pd.DataFrame:
    """One row per (task, variant, seed) with each run's own numbers."""
    out = []
    diag = diagnostics.drop_duplicates(["task", "variant", "seed", "step"])
    evals = tidy.drop_duplicates(["task", "variant", "seed", "step"])
    for (task, variant, seed), rows in diag.groupby(["task", "variant", "seed"]):
        if "q_cvae_max" not in rows or rows["q_cvae_max"].isna().all():
            continue
        gap = rows["q_cvae_max"] - rows["q_actor"]
        late = late_rows(rows.assign(q_gap=gap))
        run = {"task": task, "variant": variant, "seed": int(seed), "diag_rows": len(rows),
               "last_diag_step": int(rows["step"].max()), "q_gap": gap.mean(),
               "q_gap_late": late["q_gap"].mean(), "rows_gap_above_0": (gap > 0).mean()}
        for column in ("anchor_beats_actor", "kl_active_dims", "cvae_kl", "support_action_std",
                       "g", "anchor_actor_dist"):
            if column in rows:
                run[column] = rows[column].mean()
                run[f"{column}_late"] = late[column].mean()
        ev = evals[(evals["task"] == task) & (evals["variant"] == variant)
                   & (evals["seed"] == seed)].sort_values("step")
        run["last_eval_step"] = int(ev["step"].max()) if len(ev) else None
        run["run_dir"] = ev["run_dir"].iloc[0] if len(ev) and "run_dir" in ev else None
        run["status"] = ev["status"].iloc[0] if len(ev) and "status" in ev else None
        out.append(run)
    return pd.DataFrame(out)


def _ms_per_update(run_dir) -> float:
    try:
        # the run may be inside a bundle (analysis.io reads it in place)
        record = json.loads(read_bytes(Path(run_dir) / "run.json").decode())
        speed = record.get("updates_per_s")
        return 1000.0 / speed if speed else np.nan
    except (OSError, TypeError, ValueError):
        return np.nan


def _with_final_return(runs: pd.DataFrame, tidy: pd.DataFrame) -> pd.DataFrame:
    """runs plus final_return (the return at the last evaluation common to the (task,
    variant)'s runs) and final_step."""
    evals = tidy.drop_duplicates(["task", "variant", "seed", "step"])
    parts = []
    for (task, variant), group in runs.groupby(["task", "variant"], sort=False):
        ev = evals[(evals["task"] == task) & (evals["variant"] == variant)]
        common = int(ev.groupby("seed")["step"].max().min()) if len(ev) else None
        final = (ev[ev["step"] == common].set_index("seed")["return"] if common is not None
                 else pd.Series(dtype=float))
        parts.append(group.assign(final_return=group["seed"].map(final), final_step=common))
    return pd.concat(parts) if parts else runs.assign(final_return=np.nan, final_step=None)


def mechanism_summary(diagnostics: pd.DataFrame, tidy: pd.DataFrame, reps: int = 2000,
                      seed: int = 0) -> pd.DataFrame:
    """One row per (task, variant): means over seeds, [CI] for CI_COLUMNS (see module doc)."""
    runs = per_run(diagnostics, tidy)
    rows = []
    if runs.empty:
        return pd.DataFrame(columns=["task", "variant", "seeds"])
    runs = _with_final_return(runs, tidy)
    for (task, variant), group in runs.groupby(["task", "variant"], sort=False):
        common = group["final_step"].iloc[0]
        common = None if pd.isna(common) else int(common)
        row = {"task": task, "variant": variant, "seeds": len(group),
               "steps": int(group["last_diag_step"].min()), "final_step": common}
        for column in CI_COLUMNS:
            values = group[column].dropna().to_numpy(dtype=float)
            if len(values) == 0:
                row[column], row[f"{column}_low"], row[f"{column}_high"] = (np.nan,) * 3
                continue
            iv = stats.mean_interval([values])
            row[column], row[f"{column}_low"], row[f"{column}_high"] = iv.estimate, iv.low, iv.high
        for column in ("rows_gap_above_0", "kl_active_dims_late", "cvae_kl_late",
                       "support_action_std_late", "g_late", "anchor_actor_dist_late"):
            row[column] = group[column].mean() if column in group else np.nan
        costs = [c for c in (_ms_per_update(d) for d in group["run_dir"].dropna())
                 if np.isfinite(c)]
        row["ms_per_update"] = float(np.mean(costs)) if costs else np.nan
        row["finished"] = int((group["status"] == "finished").sum())
        rows.append(row)
    return pd.DataFrame(rows)


def _ci(row, column, digits=3):
    value = row.get(column, np.nan)
    if not np.isfinite(value):
        return "–"
    if not np.isfinite(row[column + "_low"]):
        return f"{value:.{digits}g} (no interval)"
    return (f"{value:.{digits}g} [{row[column + '_low']:.{digits}g}, "
            f"{row[column + '_high']:.{digits}g}]")


def _num(row, column, spec):
    """row[column] formatted with spec, '–' where the column is absent or not finite."""
    value = row.get(column, np.nan)
    return "–" if value is None or not np.isfinite(value) else format(value, spec)


def _inconclusive(seeds, needs):
    """' inconclusive (3 seeds < 5)' where a row has fewer seeds than a statistic of it needs
    (needs: [(label or '', minimum)], the claims' rule: analysis.claims.required_seeds), else ''."""
    short = [(label, need) for label, need in needs if seeds < need]
    if not short:
        return ""
    parts = [f"{label + ': ' if label else ''}{seeds_text(seeds)} < {need}"
             for label, need in short]
    return " inconclusive (" + "; ".join(parts) + ")"


def mechanism_table(diagnostics, tidy, out_prefix, labels=None, reps=2000, seed=0,
                    min_seeds=MIN_SEEDS):
    """Writes out_prefix.{csv,md,tex}; returns the summary. A row below the seeds its one-task
    means need (required_seeds('diagnostic_gap', 1, min_seeds)) says it is inconclusive."""
    from .io import write_csv, write_text
    from .names import display_name
    from .tables import latex_escape

    summary = mechanism_summary(diagnostics, tidy, reps, seed)
    write_csv(f"{out_prefix}.csv", summary)
    header = ["task", "variant", "seeds (finished)", "steps", "Q-CVAE max − actor Q",
              "late (last 25 %)", "rows > 0", "anchor beats actor", "g (late)",
              "anchor–actor distance (late)", "active latent dims (late)", "KL (late)",
              "support std (late)", "final return", "ms / update"]
    need = required_seeds("diagnostic_gap", 1, min_seeds)
    body = []
    for _, r in summary.iterrows():
        body.append([r["task"], display_name(r["variant"], labels),
                     f"{r['seeds']} ({r['finished']})" + _inconclusive(r["seeds"], [("", need)]),
                     str(r["steps"]), _ci(r, "q_gap"),
                     _ci(r, "q_gap_late"), _num(r, "rows_gap_above_0", ".2f"),
                     _ci(r, "anchor_beats_actor", 2), _num(r, "g_late", ".2f"),
                     _num(r, "anchor_actor_dist_late", ".2f"),
                     _num(r, "kl_active_dims_late", ".2f"), _num(r, "cvae_kl_late", ".2g"),
                     _num(r, "support_action_std_late", ".2g"), _ci(r, "final_return", 4),
                     _num(r, "ms_per_update", ".0f")])
    note = ("\nMeans over seeds; [95% t-interval over the row's seeds] (analysis/stats.py, n = "
            "the seeds column; one seed: no interval; below the claims' minimum for a one-task "
            f"mean, {need} seeds (analysis.min_seeds = {min_seeds}, raised where the measured "
            "coverage of benchmarks/measured/coverage.txt needs more), a row is evidence, not a "
            "verdict: inconclusive). Q values are the "
            "target critics' min; 'rows > 0' is the fraction of diagnostics rows where the "
            "Q-CVAE's max beats the actor (the paper: 'consistently higher'); g is Eq. "
            "(margin_cos)'s gradient correction (0: J_Q's and J_Sup's gradients agree).\n")
    write_text(f"{out_prefix}.md", markdown_table(header, body) + note)
    lines = [r"\begin{tabular}{" + "l" * len(header) + "}", r"\toprule",
             " & ".join(latex_escape(h) for h in header) + r" \\", r"\midrule"]
    lines += [" & ".join(latex_escape(c) for c in row) + r" \\" for row in body]
    lines += [r"\bottomrule", r"\end{tabular}"]
    write_text(f"{out_prefix}.tex", "\n".join(lines) + "\n")
    return summary


def mechanism_per_seed_table(diagnostics, tidy, out_prefix, labels=None) -> pd.DataFrame:
    """Every run's own mechanism numbers (per_run) and its return at its last evaluation:
    out_prefix.{csv,md}, so the per-seed numbers a results note quotes are computed."""
    from .io import write_csv, write_text
    from .names import display_name

    runs = per_run(diagnostics, tidy)
    if runs.empty:
        runs = pd.DataFrame(columns=["task", "variant", "seed", "last_eval_step"])
    evals = tidy.drop_duplicates(["task", "variant", "seed", "step"]).set_index(
        ["task", "variant", "seed", "step"])["return"]
    runs["last_return"] = [evals.get((r.task, r.variant, r.seed, r.last_eval_step), np.nan)
                           for r in runs.itertuples()]
    runs["ms_per_update"] = [_ms_per_update(d) if isinstance(d, str) else np.nan
                             for d in runs.get("run_dir", [None] * len(runs))]
    runs = runs.sort_values(["task", "variant", "seed"]).reset_index(drop=True)
    write_csv(f"{out_prefix}.csv", runs.drop(columns=["run_dir"], errors="ignore"))
    header = ["task", "variant", "seed", "status", "last eval step", "max − actor", "late",
              "rows > 0", "anchor beats actor", "g (late)", "anchor–actor distance (late)",
              "active dims (late)", "KL (late)", "support std (late)", "return (last eval)",
              "ms / update"]
    body = [[r["task"], display_name(r["variant"], labels), str(r["seed"]), str(r["status"]),
             str(r["last_eval_step"]), _num(r, "q_gap", ".3g"), _num(r, "q_gap_late", ".3g"),
             _num(r, "rows_gap_above_0", ".2f"), _num(r, "anchor_beats_actor", ".2f"),
             _num(r, "g_late", ".2f"), _num(r, "anchor_actor_dist_late", ".2f"),
             _num(r, "kl_active_dims_late", ".2f"), _num(r, "cvae_kl_late", ".2g"),
             _num(r, "support_action_std_late", ".2g"), _num(r, "last_return", ".4g"),
             _num(r, "ms_per_update", ".0f")]
            for _, r in runs.iterrows()]
    write_text(f"{out_prefix}.md", markdown_table(header, body) + (
        "\nOne row per run, each a mean over its own diagnostics rows ('late': its last "
        "quarter); the return is at the run's last evaluation (a run still going says so in "
        "'status').\n"))
    return runs


# ------------------------------------------------------------------------------ vs the default
COMPARED = ("q_gap", "q_gap_late", "anchor_beats_actor", "g_late", "final_return")


def reference_variant(variants) -> str | None:
    """The reading the others are compared against: variant 'ebp' when it ran (the plain EBP
    of a config; in studies/ebp_mechanism/config.yaml the former default, the study's reference), else
    the first variant."""
    variants = list(variants)
    return "ebp" if "ebp" in variants else (variants[0] if variants else None)


def _unpaired(other, base, column, func):
    """stats Interval of func([variant's runs], [reference's runs]) on column, every seed of
    each (the readings share only seed numbers: their runs are independent); None where a side
    has no value."""
    if column not in other or column not in base:
        return None
    x = other[column].dropna().to_numpy(dtype=float)
    y = base[column].dropna().to_numpy(dtype=float)
    if len(x) == 0 or len(y) == 0:
        return None
    return func([x], [y])


def readings_comparison(diagnostics: pd.DataFrame, tidy: pd.DataFrame, reference=None,
                        reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Each variant against the reference reading on the same task and budget, unpaired (every
    seed of each; a seed number shared by two readings pairs nothing): the difference of the
    means of each COMPARED column with Welch's 95% t-interval, and the probability that a run of
    the variant returns more than a run of the reference (Mann-Whitney, DeLong t-interval;
    analysis/stats.py). One row per (task, variant), with both seed counts and the methods.
    reps, seed: unused (the intervals are closed-form), kept for the callers."""
    columns = ["task", "variant", "reference", "seeds", "reference_seeds"]
    runs = per_run(diagnostics, tidy)
    if runs.empty:
        return pd.DataFrame(columns=columns)
    runs = _with_final_return(runs, tidy)
    reference = reference or reference_variant(dict.fromkeys(runs["variant"]))
    rows = []
    for task, group in runs.groupby("task", sort=False):
        base = group[group["variant"] == reference]
        for variant, other in group.groupby("variant", sort=False):
            if variant == reference:
                continue
            row = {"task": task, "variant": variant, "reference": reference,
                   "seeds": len(other), "reference_seeds": len(base)}
            for column, name, func in [(c, f"{c}_diff", stats.difference_interval)
                                       for c in COMPARED] + [
                    ("final_return", "poi_return", stats.improvement_interval)]:
                iv = _unpaired(other, base, column, func)
                row[name], row[f"{name}_low"], row[f"{name}_high"] = (
                    (iv.estimate, iv.low, iv.high) if iv else (np.nan,) * 3)
                row[f"{name}_method"] = iv.method if iv else ""
            rows.append(row)
    return pd.DataFrame(rows) if rows else pd.DataFrame(columns=columns)


def readings_comparison_table(diagnostics, tidy, out_prefix, labels=None, reference=None,
                              reps=2000, seed=0, min_seeds=MIN_SEEDS) -> pd.DataFrame:
    """Writes out_prefix.{csv,md} (readings_comparison); returns it. A row with fewer seeds a
    side than a statistic needs (the claims' rule, required_seeds: a Welch difference and a
    probability of improvement on one task) says it is inconclusive."""
    from .io import write_csv, write_text
    from .names import display_name

    table = readings_comparison(diagnostics, tidy, reference, reps, seed)
    write_csv(f"{out_prefix}.csv", table)
    header = ["task", "variant", "against", "seeds (variant / against)", "Δ (max − actor)",
              "Δ late", "Δ anchor beats actor", "Δ g (late)", "Δ final return",
              "P(return > against's)"]
    needs = [("Δ", required_seeds("value_error_gap", 1, min_seeds)),
             ("P", required_seeds("probability_of_improvement", 1, min_seeds))]
    body = [[r["task"], display_name(r["variant"], labels),
             display_name(r["reference"], labels),
             f"{r['seeds']} / {r['reference_seeds']}"
             + _inconclusive(min(r["seeds"], r["reference_seeds"]), needs),
             _ci(r, "q_gap_diff"), _ci(r, "q_gap_late_diff"), _ci(r, "anchor_beats_actor_diff", 2),
             _ci(r, "g_late_diff", 2), _ci(r, "final_return_diff", 4), _ci(r, "poi_return", 2)]
            for _, r in table.iterrows()]
    note = ("\nEach reading minus the reference reading, unpaired: every seed of each (the "
            "readings share only seed numbers, their runs are independent). [95% interval]: "
            "Welch's t-interval for each Δ, DeLong's t-interval for P(return > against's) "
            "(analysis/stats.py; n = the seed counts shown; coverage in "
            f"benchmarks/measured/coverage.txt). Below the seeds a side each statistic needs "
            f"(the claims' minimum of evidence: {needs[0][1]} for a Δ, {needs[1][1]} for P on one "
            f"task; analysis.min_seeds = {min_seeds}) a row is evidence, not a verdict: "
            "inconclusive. A positive Δ (max − actor) "
            "moves the Q-CVAE's max towards or above the actor's Q. P(return > against's) is "
            "the probability of improvement at each reading's last common evaluation: 0.5 is no "
            "difference.\n")
    write_text(f"{out_prefix}.md", markdown_table(header, body) + note)
    return table


CLAIMS_FILE = Path(__file__).resolve().parents[1] / "tables" / "paper" / "claims.yaml"


def qcvae_claims(diagnostics, tidy, out_prefix, reps=2000, seed=0, claims_file=CLAIMS_FILE,
                 variant=None):
    """The claims file's Q-CVAE claims (statistic diagnostic_gap) as verdicts from these runs:
    out_prefix.{md,tex,csv}, the same rows as the workflow's claims table. variant: judge that
    reading in the place of the variant the claims name. Returns the table."""
    import dataclasses

    import envs

    from . import claims

    chosen = [c for c in claims.load_claims(claims_file, envs.SUITES)
              if c.statistic == "diagnostic_gap"]
    if variant:
        chosen = [dataclasses.replace(c, pairs=[(variant, None)]) for c in chosen]
    table = claims.evaluate_claims(chosen, claims.Inputs(tidy, diagnostics=diagnostics),
                                   reps=reps, seed=seed)
    claims.write_claims_table(table, out_prefix)
    return table
