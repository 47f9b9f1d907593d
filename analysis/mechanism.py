"""EBP's mechanism in one table (table kind `mechanism`, docs/ebp_mechanism.md): per (task,
variant), does the Q-CVAE's anchor beat the actor, is its latent alive, what does the variant
return, and what does an update cost. Every number is a mean over seeds with a stratified-
bootstrap 95% interval over seeds (rliable, seeded) where it says [CI].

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

from .claims import gap_of_means, interval, late_rows, mean_over_tasks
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
            value, low, high = interval([values[:, None]], mean_over_tasks, reps, seed)
            row[column], row[f"{column}_low"], row[f"{column}_high"] = value, low, high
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
    return (f"{value:.{digits}g} [{row[column + '_low']:.{digits}g}, "
            f"{row[column + '_high']:.{digits}g}]")


def _num(row, column, spec):
    """row[column] formatted with spec, '–' where the column is absent or not finite."""
    value = row.get(column, np.nan)
    return "–" if value is None or not np.isfinite(value) else format(value, spec)


def mechanism_table(diagnostics, tidy, out_prefix, labels=None, reps=2000, seed=0):
    """Writes out_prefix.{csv,md,tex}; returns the summary."""
    from .io import write_csv, write_text
    from .names import display_name
    from .tables import latex_escape

    summary = mechanism_summary(diagnostics, tidy, reps, seed)
    write_csv(f"{out_prefix}.csv", summary)
    header = ["task", "variant", "seeds (finished)", "steps", "Q-CVAE max − actor Q",
              "late (last 25 %)", "rows > 0", "anchor beats actor", "g (late)",
              "anchor–actor distance (late)", "active latent dims (late)", "KL (late)",
              "support std (late)", "final return", "ms / update"]
    body = []
    for _, r in summary.iterrows():
        body.append([r["task"], display_name(r["variant"], labels),
                     f"{r['seeds']} ({r['finished']})", str(r["steps"]), _ci(r, "q_gap"),
                     _ci(r, "q_gap_late"), _num(r, "rows_gap_above_0", ".2f"),
                     _ci(r, "anchor_beats_actor", 2), _num(r, "g_late", ".2f"),
                     _num(r, "anchor_actor_dist_late", ".2f"),
                     _num(r, "kl_active_dims_late", ".2f"), _num(r, "cvae_kl_late", ".2g"),
                     _num(r, "support_action_std_late", ".2g"), _ci(r, "final_return", 4),
                     _num(r, "ms_per_update", ".0f")])
    note = ("\nMeans over seeds; [95% stratified-bootstrap CI over seeds]. Q values are the "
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
    of a config; in config/mechanism.yaml the former default, the study's reference), else
    the first variant."""
    variants = list(variants)
    return "ebp" if "ebp" in variants else (variants[0] if variants else None)


def _paired(other, base, seeds, column, func, reps, seed):
    """(value, low, high) of func(variant's runs, reference's runs) on column over seeds; NaNs
    where the column or a seed's value is missing."""
    if not seeds or column not in other or column not in base:
        return (np.nan,) * 3
    x = other.loc[seeds, column].to_numpy(dtype=float)[:, None]
    y = base.loc[seeds, column].to_numpy(dtype=float)[:, None]
    if np.isnan(x).any() or np.isnan(y).any():
        return (np.nan,) * 3
    return interval([x, y], func, reps, seed)


def _difference(x, y):
    """mean(x) - mean(y): claims.gap_of_means with its arguments the other way round."""
    return gap_of_means(y, x)


def readings_comparison(diagnostics: pd.DataFrame, tidy: pd.DataFrame, reference=None,
                        reps: int = 2000, seed: int = 0) -> pd.DataFrame:
    """Each variant against the reference reading on the same task and budget, over the seeds
    both ran (paired by seed, as the claims table pairs runs): the difference of the means of
    each COMPARED column with its stratified-bootstrap 95% interval, and the probability that a
    run of the variant returns more than a run of the reference (rliable's probability of
    improvement, with its interval). One row per (task, variant)."""
    from rliable import metrics

    columns = ["task", "variant", "reference", "seeds"]
    runs = per_run(diagnostics, tidy)
    if runs.empty:
        return pd.DataFrame(columns=columns)
    runs = _with_final_return(runs, tidy)
    reference = reference or reference_variant(dict.fromkeys(runs["variant"]))
    rows = []
    for task, group in runs.groupby("task", sort=False):
        base = group[group["variant"] == reference].set_index("seed")
        for variant, other in group.groupby("variant", sort=False):
            if variant == reference:
                continue
            other = other.set_index("seed")
            seeds = sorted(set(base.index) & set(other.index))
            row = {"task": task, "variant": variant, "reference": reference,
                   "seeds": len(seeds)}
            for column in COMPARED:
                (row[f"{column}_diff"], row[f"{column}_diff_low"], row[f"{column}_diff_high"]) = \
                    _paired(other, base, seeds, column, _difference, reps, seed)
            row["poi_return"], row["poi_return_low"], row["poi_return_high"] = _paired(
                other, base, seeds, "final_return", metrics.probability_of_improvement, reps, seed)
            rows.append(row)
    return pd.DataFrame(rows) if rows else pd.DataFrame(columns=columns)


def readings_comparison_table(diagnostics, tidy, out_prefix, labels=None, reference=None,
                              reps=2000, seed=0) -> pd.DataFrame:
    """Writes out_prefix.{csv,md} (readings_comparison); returns it."""
    from .io import write_csv, write_text
    from .names import display_name

    table = readings_comparison(diagnostics, tidy, reference, reps, seed)
    write_csv(f"{out_prefix}.csv", table)
    header = ["task", "variant", "against", "common seeds", "Δ (max − actor)", "Δ late",
              "Δ anchor beats actor", "Δ g (late)", "Δ final return", "P(return > against's)"]
    body = [[r["task"], display_name(r["variant"], labels),
             display_name(r["reference"], labels), str(r["seeds"]),
             _ci(r, "q_gap_diff"), _ci(r, "q_gap_late_diff"), _ci(r, "anchor_beats_actor_diff", 2),
             _ci(r, "g_late_diff", 2), _ci(r, "final_return_diff", 4), _ci(r, "poi_return", 2)]
            for _, r in table.iterrows()]
    note = ("\nEach reading minus the reference reading, over the seeds both ran (paired by "
            "seed); [95% stratified-bootstrap CI over seeds]. A positive Δ (max − actor) moves "
            "the Q-CVAE's max towards or above the actor's Q. P(return > against's) is rliable's "
            "probability of improvement at the last common evaluation: 0.5 is no difference.\n")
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


# ------------------------------------------------------------------------------ snapshot
MECHANISM_CONFIG = Path(__file__).resolve().parents[1] / "config" / "mechanism.yaml"


def config_labels(config=MECHANISM_CONFIG) -> dict:
    """{variant: label} of a workflow config's variants (the names its runs are filed under);
    {} when the file is absent or has none."""
    import yaml

    try:
        variants = yaml.safe_load(Path(config).read_text()).get("variants") or {}
    except (OSError, AttributeError, yaml.YAMLError):
        return {}
    return {name: v["label"] for name, v in variants.items()
            if isinstance(v, dict) and v.get("label")}


def snapshot(results, out, reps=2000, seed=0, labels_from=MECHANISM_CONFIG):
    """The mechanism study as it stands, from whatever runs exist under RESULTS/runs (finished
    or still running; the tables say which): per experiment (the budget folder: 50k steps =
    'mechanism', the start-1000 screening budget = 'screening') the mechanism table, the
    mechanism and q_values figures, and a copy of every run's eval.csv, diagnostics.csv and
    run.json under OUT/runs (small: commit them), a per-seed table
    (OUT/<experiment>_mechanism_per_seed.*), each reading against the reference one
    (OUT/<experiment>_mechanism_vs_default.*), the q_values figure once per variant
    (OUT/<experiment>_q_values[_<variant>].*), variants labelled as config/mechanism.yaml labels
    them (labels_from); for the full budget also the Q-CVAE claims'
    verdicts (OUT/mechanism_claims.*), and again with each other EBP reading in the place of
    the claims' variant 'ebp' (OUT/mechanism_claims_<variant>.*).
    The workflow builds the same tables once every
    run has finished (config/mechanism.yaml); this is for a study still under way."""
    from . import figures
    from .snapshot import collect
    from .tidy import load_diagnostics, load_runs

    out = Path(out)
    labels = config_labels(labels_from)
    records = collect(results, out, lambda budget: "screening" if "-start" in budget
                      else "mechanism")
    tidy, diagnostics = load_runs(records), load_diagnostics(records)
    for experiment in sorted({r["experiment"] for r in records}):
        t = tidy[tidy["experiment"] == experiment]
        d = diagnostics[diagnostics["experiment"] == experiment]
        mechanism_table(d, t, out / f"{experiment}_mechanism", labels, reps=reps, seed=seed)
        mechanism_per_seed_table(d, t, out / f"{experiment}_mechanism_per_seed", labels)
        variants = list(dict.fromkeys(t["variant"]))
        tasks = list(dict.fromkeys(t["task"]))
        figures.mechanism_figure(d, out / f"{experiment}_mechanism_figure", tasks, variants,
                                 labels=labels)
        reference = reference_variant(variants)
        readings_comparison_table(d, t, out / f"{experiment}_mechanism_vs_default", labels,
                                  reference=reference, reps=reps, seed=seed)
        # the paper's figure for the reference reading, and again for each other reading
        for variant in variants:
            suffix = "" if variant == reference else f"_{variant}"
            figures.q_value_evolution(d, out / f"{experiment}_q_values{suffix}", tasks=tasks,
                                      variant=variant)
        figures.learning_curve_grid(t, out / f"{experiment}_learning_curves", tasks=tasks,
                                    variants=variants, labels=labels)
        if experiment == "mechanism":   # the screening's budget is not the paper's protocol
            # the claims name variant 'ebp': each other EBP reading is judged in its place
            qcvae_claims(d, t, out / f"{experiment}_claims", reps=reps, seed=seed)
            ebps = set(t.loc[t["algo"].isin(QCVAE_ALGOS), "variant"])
            for variant in (v for v in variants if v in ebps and v != "ebp"):
                qcvae_claims(d, t, out / f"{experiment}_claims_{variant}", reps=reps, seed=seed,
                             variant=variant)
    return records


if __name__ == "__main__":
    import sys

    from .snapshot import main

    main(sys.argv[1:], snapshot, "analysis.mechanism", "results/mechanism docs/ebp_mechanism")
