"""The paper's empirical claims as computed verdicts (tables/paper/claims.yaml, docs/claims.md).

Each claim names a statistic, the comparison it rests on, and a rule; `evaluate_claims` computes,
from whatever runs a config made, one row per claim: the statistic, its 95% interval over the
per-seed values (analysis/stats.py: a t-interval built for few seeds, stratified over tasks;
its coverage is measured by benchmarks/coverage.py), n (the fewest seeds of any task and
variant behind it), the interval's method, the paper's number, and the verdict:

- supported / contradicted: the part's test against the rule's threshold rejects (Holm over
  the claim's parts), on the claim's side / on the other side; for one part this is "the 95%
  interval lies wholly on the claim's side of the threshold / wholly on the other";
- inconclusive: not rejected, or too few seeds: "inconclusive (3 seeds < 5)" below the
  minimum of evidence (analysis.min_seeds, default 5 per task and variant, raised per statistic
  to the seed count where the interval's measured coverage reaches 0.93, MEASURED_MIN_SEEDS);
  the statistic and its interval are still shown;
- not run: a run the comparison needs is missing or does not reach the claim's step (the row
  names what is missing).
A verdict from runs shorter than the claim's horizon says so: "supported at 10K (paper: 2M)".
Where the paper gives a number, `magnitude` says whether it lies inside our interval
(consistent / ours higher / ours lower). An inconclusive or not-run claim says what would
decide it (`to_decide`): seeds per cell for 80% power and their CPU core-hours.

Statistics (per task, over the seeds of each variant; the variants' seeds are independent
samples, nothing is paired and no seed is dropped):

- average_gain: 100 * (mean over tasks of mean(target) / mean(baseline) - 1), in %; this
  definition reproduces all six gains the paper quotes from its own table (docs/claims.md);
- probability_of_improvement: P(target > baseline), the mean over tasks of the per-task
  Mann-Whitney estimate (rliable's probability_of_improvement);
- normalised_score: the mean over tasks of (return - random) / (reference max - random), with
  tables/paper/reference_scores.csv (random policy = 0, the paper's best = 1);
- diagnostic_gap: the mean over a run's diagnostics rows of column a - column b (e.g.
  q_cvae_max - q_actor), averaged over seeds and tasks; `window: late` takes only the run's
  last quarter of rows (LATE_FRACTION; the paper's "in the later stages of training");
- value_error_gap: ToyEnv, mean |Q(s, pi(s)) - V_pi(s)| over the state grid of the baseline
  minus the target's (V_pi: the learned policy's own discounted return from s, rolled out);
- late_slope_gap: the least-squares slope of a run's return against steps over the later half
  of training (evaluations after half the claim's step), per 1M steps, target minus baseline.

A claim over several comparisons (`pairs`, or `per_task: true`) holds only when every part
does: supported when every part is supported, contradicted when any part is, inconclusive
otherwise; Holm's step-down correction over its parts keeps one family-wise error rate (0.05)
per claim; its row shows the weakest part.

Runs: for each (task, variant) the runs of one experiment are used, the one with the longest
budget (ties: more seeds, then the experiment's name), so runs of different budgets never mix.
`step: N` uses each run's evaluation at step N; `step: final` the last step every run of the
comparison reaches (the row says which).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pandas as pd

from . import stats
from .claims_file import (CLAIM_KEYS, SCHEMA_VERSION, STATISTICS, WINDOWS, Claim,  # noqa: F401
                          ClaimsError, Rule, load_claims, parse_claims)
from .names import step_label

VERDICTS = ("supported", "contradicted", "inconclusive", "not run")
CONFIDENCE = 0.95
LATE_FRACTION = 0.25
COLUMNS = ["id", "claim", "where", "comparison", "statistic", "at_step", "paper_step", "value",
           "ci_low", "ci_high", "n", "method", "paper_value", "magnitude", "rule", "verdict",
           "decision", "seeds_to_decide", "core_hours_to_decide", "to_decide", "detail"]


# ------------------------------------------------------------------------------ choosing runs
def select_runs(tidy: pd.DataFrame) -> pd.DataFrame:
    """Per (task, variant) the rows of one experiment: the longest budget, then the most seeds,
    then the first experiment name; duplicate (seed, step) rows dropped."""
    if tidy.empty:
        return tidy
    stats = (tidy.groupby(["task", "variant", "experiment"])
             .agg(budget=("budget", "max"), seeds=("seed", "nunique")).reset_index())
    stats = stats.sort_values(["task", "variant", "budget", "seeds", "experiment"],
                              ascending=[True, True, False, False, True])
    chosen = stats.drop_duplicates(["task", "variant"])[["task", "variant", "experiment"]]
    out = tidy.merge(chosen, on=["task", "variant", "experiment"])
    return out.drop_duplicates(["task", "variant", "seed", "step"])


def _per_task(tidy, variant, tasks, measure):
    """{task: measure(rows of the variant on the task)} and the missing parts (text): "no runs",
    or the reason measure gives when it returns (None, reason)."""
    out, missing = {}, []
    for task in tasks:
        rows = tidy[(tidy["variant"] == variant) & (tidy["task"] == task)]
        if rows.empty:
            missing.append(f"{variant} on {task}: no runs")
            continue
        value, reason = measure(rows)
        if value is None:
            missing.append(f"{variant} on {task}: {reason}")
            continue
        out[task] = value
    return out, missing


def _runs_at(tidy, variant, tasks, step):
    """{task: {seed: return at step}} and the missing parts (text)."""
    def at_step(rows):
        at = rows[rows["step"] == step]
        at = at[np.isfinite(at["return"].astype(float))]
        if at.empty:
            return None, f"runs end at step {int(rows['step'].max())}, before {step}"
        return dict(zip(at["seed"].astype(int), at["return"].astype(float))), None
    return _per_task(tidy, variant, tasks, at_step)


def _final_step(tidy, variants, tasks):
    """The last step every run of the variants on the tasks reaches (None: some have no runs)."""
    rows = tidy[tidy["variant"].isin(variants) & tidy["task"].isin(tasks)]
    if rows.empty:
        return None
    ends = rows.groupby(["task", "variant", "seed"])["step"].max()
    return int(ends.min())


# ------------------------------------------------------------------------------ the statistics
def average_gain(x, y):
    """Eq. of the paper's 'average performance gain': 100 * (mean over tasks of
    mean_runs(x) / mean_runs(y) - 1). x, y: (runs x tasks)."""
    return np.array([100.0 * (np.mean(x.mean(axis=0) / y.mean(axis=0)) - 1.0)])


def mean_over_tasks(x):
    return np.array([x.mean(axis=0).mean()])


def interval(arrays, func, reps, seed):
    """Point estimate and stratified-bootstrap 95% percentile interval of func(*arrays) with
    rliable, each array resampled on its own (StratifiedIndependentBootstrap): for the rliable
    figures and benchmarks/coverage.py, not the verdicts. np.random.seed(seed) right before the
    call: rliable 1.2's random_state does not seed its bootstrap, which draws from numpy's
    global generator (docs/claims.md)."""
    from rliable import library as rly

    np.random.seed(seed)
    point, ci = rly.get_interval_estimates({"k": list(arrays)}, func, reps=reps,
                                           confidence_interval_size=CONFIDENCE)
    low, high = np.ravel(ci["k"])[:2]
    return float(np.ravel(point["k"])[0]), float(low), float(high)


# ------------------------------------------------------------------------------ evaluation
@dataclass
class Inputs:
    """The tables a config made: tidy eval rows (all experiments), diagnostics, value profiles,
    and the reference scores {task: (random, best)}."""
    tidy: pd.DataFrame
    diagnostics: pd.DataFrame = None
    value_profiles: pd.DataFrame = None
    reference: dict = field(default_factory=dict)


def _run_values(claim, inputs, variant, step):
    """{task: {seed: per-run value}} for one variant, and the missing parts."""
    if claim.statistic in ("average_gain", "probability_of_improvement", "normalised_score"):
        values, missing = _runs_at(inputs.tidy, variant, claim.tasks, step)
        if claim.statistic == "normalised_score":
            for task in list(values):
                if task not in inputs.reference:
                    missing.append(f"{task}: no reference score")
                    del values[task]
                    continue
                lo, hi = inputs.reference[task]
                values[task] = {s: (v - lo) / (hi - lo) for s, v in values[task].items()}
        return values, missing
    if claim.statistic == "diagnostic_gap":
        return _diagnostic_values(inputs, variant, claim.tasks, claim.columns, claim.window)
    if claim.statistic == "late_slope_gap":
        return _late_slopes(inputs.tidy, variant, claim.tasks, step)
    return _value_errors(inputs, variant, claim.tasks)


def late_slope(steps, returns):
    """Least-squares slope of return against step, per 1M steps."""
    steps, returns = np.asarray(steps, float), np.asarray(returns, float)
    return float(np.polyfit(steps / 1e6, returns, 1)[0])


def _late_slopes(tidy, variant, tasks, step):
    """{task: {seed: slope over the evaluations in (step / 2, step]}} (at least 2 evaluations)."""
    def slopes(rows):
        late = rows[(rows["step"] > step / 2) & (rows["step"] <= step)]
        late = late[np.isfinite(late["return"].astype(float))]
        found = {int(s): late_slope(g["step"], g["return"]) for s, g in late.groupby("seed")
                 if len(g) >= 2 and int(g["step"].max()) == step}
        return (found, None) if found else \
            (None, f"fewer than 2 evaluations in the later half up to step {step}")
    return _per_task(tidy, variant, tasks, slopes)


def _chosen_experiment(inputs, variant, task):
    rows = inputs.tidy[(inputs.tidy["variant"] == variant) & (inputs.tidy["task"] == task)]
    return rows["experiment"].iloc[0] if len(rows) else None


def late_rows(rows: pd.DataFrame) -> pd.DataFrame:
    """One run's last LATE_FRACTION of diagnostics rows (at least one)."""
    rows = rows.sort_values("step")
    return rows.tail(max(1, int(np.ceil(LATE_FRACTION * len(rows)))))


def _diagnostic_values(inputs, variant, tasks, columns, window="whole"):
    a, b = columns
    frame, out, missing = inputs.diagnostics, {}, []
    for task in tasks:
        experiment = _chosen_experiment(inputs, variant, task)
        rows = (frame[(frame["variant"] == variant) & (frame["task"] == task)
                      & (frame["experiment"] == experiment)]
                if frame is not None and len(frame) and experiment is not None else None)
        if rows is None or rows.empty or a not in rows or b not in rows:
            missing.append(f"{variant} on {task}: no diagnostics {a}, {b}")
            continue
        rows = rows.drop_duplicates(["seed", "step"])
        if window == "late":   # each seed's own last quarter
            rows = pd.concat(late_rows(seed_rows) for _, seed_rows in rows.groupby("seed"))
        gap = (rows[a] - rows[b]).groupby(rows["seed"]).mean().dropna()
        if gap.empty:
            missing.append(f"{variant} on {task}: no finite {a} - {b}")
            continue
        out[task] = {int(s): float(v) for s, v in gap.items()}
    return out, missing


def _value_errors(inputs, variant, tasks):
    frame, out, missing = inputs.value_profiles, {}, []
    for task in tasks:
        rows = (frame[(frame["variant"] == variant) & (frame["task"] == task)]
                if frame is not None and len(frame) else None)
        if rows is None or rows.empty or "true_value" not in rows:
            missing.append(f"{variant} on {task}: no value profile with true_value")
            continue
        rows = rows.drop_duplicates(["seed", "s"])
        error = (rows["value"] - rows["true_value"]).abs().groupby(rows["seed"]).mean()
        out[task] = {int(s): float(v) for s, v in error.items()}
    return out, missing


UNITS = {"average_gain": " %", "late_slope_gap": " return per 1M steps"}


def _part(claim, inputs, target, baseline, step, reps, seed, tasks):
    """One comparison: (Interval, per-task values of target and baseline) and what is missing.
    Every seed of each variant is used: the variants' seeds are independent samples (a seed
    number shared by two variants pairs nothing), so counts may differ."""
    sub = Claim(**{**claim.__dict__, "tasks": tasks})
    x, missing = _run_values(sub, inputs, target, step)
    y, missing_y = _run_values(sub, inputs, baseline, step) if baseline else ({}, [])
    missing += missing_y
    if missing:
        return None, missing
    xs = [np.array([x[t][s] for s in sorted(x[t])]) for t in tasks]
    ys = [np.array([y[t][s] for s in sorted(y[t])]) for t in tasks] if baseline else None
    if min(len(v) for v in xs + (ys or [])) == 0:
        return None, [f"{target}: no seeds"]
    return (SMALL_SAMPLE[claim.statistic](xs, ys), xs, ys), []


# the verdicts' intervals (analysis/stats.py; coverage measured in benchmarks/measured/coverage.txt)
SMALL_SAMPLE = {
    "average_gain": stats.gain_interval,
    "probability_of_improvement": stats.improvement_interval,
    "normalised_score": lambda xs, ys: stats.mean_interval(xs),
    "diagnostic_gap": lambda xs, ys: stats.mean_interval(xs),
    "value_error_gap": lambda xs, ys: stats.difference_interval(ys, xs),   # baseline - target
    "late_slope_gap": lambda xs, ys: stats.difference_interval(xs, ys),
}
# the smallest seed count per task and variant at which the statistic's interval covers >= 0.93
# on every distribution benchmarks/coverage.py simulates (normal, lognormal, a some-seeds-fail
# mixture), and within Monte-Carlo noise of it at every larger count (benchmarks/measured/
# coverage.txt), {statistic: {tasks: seeds}}; a part over T tasks takes the entry of the largest
# measured task count <= T. analysis.min_seeds (default 5) applies on top.
_MEAN = {1: 40, 3: 5, 8: 2}          # t (stratified); one task: the failure mixture needs 40
_DIFFERENCE = {1: 3, 3: 2, 8: 2}     # Welch t (stratified)
MEASURED_MIN_SEEDS = {
    "average_gain": {1: 3, 3: 3, 8: 10},   # 8 tasks: the failure mixture needs 10
    "probability_of_improvement": {1: 20, 3: 3, 8: 2},
    "normalised_score": _MEAN,
    "diagnostic_gap": _MEAN,
    "value_error_gap": _DIFFERENCE,
    "late_slope_gap": _DIFFERENCE,
}
ALPHA = 1 - CONFIDENCE
MIN_SEEDS = 5
PAPER_HORIZON = 2_000_000   # the paper trains every run it shows to 2M steps
# CPU ms per update at paper widths, one thread, one member, read from the measurement the paper
# grid's cost rests on (benchmarks/measured/update_speed_halfcheetah.json, HalfCheetah's 17 / 6
# dims; Ant's and Humanoid's larger inputs cost more: update_speed_{ant,humanoid}_dims.txt): the
# cost of what would decide a claim
UPDATE_SPEED_FILE = Path(__file__).resolve().parents[1] / "benchmarks" / "measured" / \
    "update_speed_halfcheetah.json"


def _measured_ms_per_update(path=UPDATE_SPEED_FILE) -> dict:
    """{algo: CPU ms per update} of update_speed.py's --json output (its built-in rows)."""
    results = json.loads(Path(path).read_text())["results"]
    return {algo: 1000.0 * row["cpu_s"] for algo, row in results.items()
            if ":" not in algo and algo != "reference"   # sfujim's plain TD3, no algorithm here
            and isinstance(row, dict) and "cpu_s" in row}


MS_PER_UPDATE = _measured_ms_per_update()


def required_seeds(statistic, n_tasks, min_seeds=MIN_SEEDS):
    """The seeds per task and variant a part needs before it can be decided."""
    table = MEASURED_MIN_SEEDS[statistic]
    measured = table[max([t for t in table if t <= n_tasks] or [min(table)])]
    return max(min_seeds, measured)


def _decide(claim, results, min_seeds):
    """Each part's verdict with Holm's correction over the claim's parts (one family-wise error
    rate per claim): a part is decided where its Holm-adjusted p (H0: the statistic equals the
    rule's threshold, two-sided t) is below ALPHA, on the side its estimate lies; a part below
    its minimum of seeds is never decided."""
    adjusted = stats.holm([r["interval"].p_value(claim.rule.threshold) for r in results])
    for r, p in zip(results, adjusted):
        iv, need = r["interval"], required_seeds(claim.statistic, len(r["tasks"]), min_seeds)
        r["p_holm"], r["need"] = float(p), need
        if iv.n < need:
            r["verdict"] = "inconclusive"
        elif p < ALPHA and np.isfinite(iv.low):
            above = iv.estimate > claim.rule.threshold
            r["verdict"] = "supported" if above == (claim.rule.side == "above") else "contradicted"
        else:
            r["verdict"] = "inconclusive"
    verdicts = [r["verdict"] for r in results]
    return ("supported" if all(v == "supported" for v in verdicts) else
            "contradicted" if "contradicted" in verdicts else "inconclusive")


def magnitude(paper_value, low, high):
    """The paper's number against our interval: consistent / ours higher / ours lower."""
    if not isinstance(paper_value, (int, float)) or not (np.isfinite(low) and np.isfinite(high)):
        return ""
    return "ours higher" if low > paper_value else "ours lower" if high < paper_value \
        else "consistent"


def _horizon(claim):
    """The paper's step for the claim: its paper_step, PAPER_HORIZON where that is a phrase
    ("whole run", "later stages"), None where the claim gives none."""
    if claim.paper_step is None:
        return None
    return claim.paper_step if isinstance(claim.paper_step, int) else PAPER_HORIZON


def _algo(variant):
    """The algorithm of a variant by the paper config's naming (ebp-alpha0.05 -> ebp)."""
    return variant.split("-")[0]


def _paper_cells(paper, variants, tasks, step):
    """{(variant, task): (mean, std)} from the paper's table at step, or None where a cell is
    missing."""
    if paper is None or not len(paper):
        return None
    at = paper[paper["step"] == step].set_index(["algo", "task"])
    out = {}
    for v in variants:
        for t in tasks:
            if (v, t) not in at.index:
                return None
            out[v, t] = (float(at.loc[(v, t), "mean"]), float(at.loc[(v, t), "std"]))
    return out


def _effect(claim, a, b, tasks, cells):
    """The standardised effect d of one part, in the units of the t power of its test (two
    samples when the part has a baseline, else one), from {(variant, task): (mean, std)}."""
    if b is None:      # one sample against the threshold: d = (mean - threshold) T / sqrt(sum s^2)
        m = np.mean([cells[a, t][0] for t in tasks]) - claim.rule.threshold
        spread = np.sqrt(sum(cells[a, t][1] ** 2 for t in tasks))
        return (m * len(tasks) / spread if spread > 0 else np.inf * np.sign(m)), False
    mx, sx = np.array([cells[a, t] for t in tasks]).T
    my, sy = np.array([cells[b, t] for t in tasks]).T
    if claim.statistic == "probability_of_improvement":   # per task standardised, then pooled
        d = [stats.cohens_d(*p) for p in zip(mx, sx, my, sy)]
        return float(np.sum(d) / np.sqrt(len(tasks))), True
    if claim.statistic == "average_gain":   # the delta method's se at n seeds per variant
        r = mx / my
        gain = 100 * (r.mean() - 1) - claim.rule.threshold
        spread = np.sum(r ** 2 * ((sx / mx) ** 2 + (sy / my) ** 2))
        return _ratio(gain * len(tasks) * np.sqrt(2), 100 * np.sqrt(spread)), True
    diff = np.sum(mx - my) * (-1 if claim.statistic == "value_error_gap" else 1)
    return _ratio(diff, np.sqrt(np.sum((sx ** 2 + sy ** 2) / 2))), True


def _ratio(effect, spread):
    return float(effect / spread) if spread > 0 else float(np.inf * np.sign(effect))


def _observed_cells(values_x, values_y, a, b, tasks):
    cells = {}
    for v, vals in ((a, values_x), (b, values_y)):
        if v is None or vals is None:
            continue
        for t, z in zip(tasks, vals):
            cells[v, t] = (float(np.mean(z)), float(np.std(z, ddof=1)) if len(z) > 1 else np.nan)
    return cells


def what_it_takes(claim, inputs, parts, paper, min_seeds):
    """(seeds per cell, core-hours, text): seeds per (task, variant) for 80% power on every part
    at the paper's effect (its table's means and stds, 10 seeds) or, where the paper gives none,
    the observed one, at alpha / (number of parts) (Holm's first step), at the claim's step;
    the core-hours of the runs still missing at paper widths (MS_PER_UPDATE, one update per
    environment step; environment steps and evaluations add a few per cent)."""
    step = claim.step if isinstance(claim.step, int) else (_horizon(claim) or PAPER_HORIZON)
    m, needs, sources, unknown_effect = len(parts), [], set(), ""
    for a, b, tasks, observed in parts:
        variants = [v for v in (a, b) if v]
        floor = required_seeds(claim.statistic, len(tasks), min_seeds)
        cells = (_paper_cells(paper, variants, tasks, step)
                 if claim.statistic in ("average_gain", "probability_of_improvement") else None)
        source = "the paper's effect"
        if cells is None:
            cells, source = (_observed_cells(*observed, a, b, tasks) if observed else {}), \
                "the observed effect"
        if not cells or any(not np.isfinite(c[1]) for c in cells.values()):
            unknown_effect = "no effect known (the paper gives none; too few seeds ran)"
            needs.append(floor)
            continue
        d, two = _effect(claim, a, b, tasks, cells)
        n = stats.seeds_for_power(d, 0.8, ALPHA / m, two)
        if n is None:
            return None, None, f"no seed count decides it (effect {d:.2g} at {source})"
        needs.append(max(n, floor))
        sources.add(source)
    need = max(needs)
    hours, no_cost = _missing_core_hours(inputs.tidy, parts, need, step)
    alpha = f"alpha {ALPHA:g}" + (f"/{m} (Holm's first step)" if m > 1 else "")
    if unknown_effect:
        text = (f"{unknown_effect}: at least {need} seeds per task and variant (the minimum of "
                f"evidence) at {step_label(step)}, {hours:,.0f} CPU core-hours more at paper "
                f"widths")
    else:
        text = (f"{need} seeds per task and variant for 80% power at "
                f"{' / '.join(sorted(sources))} ({alpha}) at {step_label(step)}: {hours:,.0f} "
                f"CPU core-hours more at paper widths")
    if no_cost:
        text += f" (no update cost for {', '.join(sorted(no_cost))})"
    return need, round(hours, 1), text


def _missing_core_hours(tidy, parts, need, step):
    """CPU core-hours of the runs each (variant, task) of the parts still lacks to have `need`
    seeds reaching `step` (MS_PER_UPDATE, one update per environment step), and the variants
    with no known update cost."""
    hours, no_cost = 0.0, set()
    variants = sorted({v for a, b, _, _ in parts for v in (a, b) if v})
    tasks = sorted({t for _, _, ts, _ in parts for t in ts})
    for v in variants:
        if _algo(v) not in MS_PER_UPDATE:
            no_cost.add(v)
            continue
        for t in tasks:
            rows = tidy[(tidy["variant"] == v) & (tidy["task"] == t)] if len(tidy) else tidy
            have = int((rows.groupby("seed")["step"].max() >= step).sum()) if len(rows) else 0
            hours += max(0, need - have) * step * MS_PER_UPDATE[_algo(v)] / 3.6e6
    return hours, no_cost


def evaluate_claim(claim: Claim, inputs: Inputs, reps=2000, seed=0, min_seeds=MIN_SEEDS,
                   paper=None) -> dict:
    """One row of the claims table (see the module doc); paper: the paper's table
    (tables/paper/gym_results.csv via tables.load_paper_results) for the power computation."""
    variants = sorted({v for pair in claim.pairs for v in pair if v})
    step = claim.step
    if step == "final":
        step = _final_step(inputs.tidy, variants, claim.tasks)
    whole_run = claim.statistic in ("diagnostic_gap", "value_error_gap")
    row = {"id": claim.id, "claim": claim.words, "where": claim.where,
           "comparison": claim.comparison(), "statistic": claim.statistic,
           "at_step": (("last quarter of the run" if claim.window == "late" else "whole run")
                       if claim.statistic == "diagnostic_gap" else "end of run")
           if whole_run else (step_label(step) if step else ""),
           "paper_step": step_label(claim.paper_step) if isinstance(claim.paper_step, int)
           else (claim.paper_step or ""),
           "paper_value": claim.paper_value if claim.paper_value is not None else "",
           "rule": claim.rule.text(UNITS.get(claim.statistic, "")),
           "value": np.nan, "ci_low": np.nan, "ci_high": np.nan, "n": np.nan,
           "method": stats_method(claim.statistic), "magnitude": "", "seeds_to_decide": np.nan,
           "core_hours_to_decide": np.nan, "to_decide": ""}
    parts = [(a, b, tasks) for a, b in claim.pairs
             for tasks in ([[t] for t in claim.tasks] if claim.per_task else [claim.tasks])]

    def to_decide(observed):
        need, hours, text = what_it_takes(claim, inputs, [p + (o,) for p, o in
                                                          zip(parts, observed)], paper, min_seeds)
        return {"seeds_to_decide": need if need else np.nan,
                "core_hours_to_decide": hours if hours is not None else np.nan,
                "to_decide": text}

    if step is None and not whole_run:
        return {**row, "verdict": "not run", "decision": "not run",
                **to_decide([None] * len(parts)),
                "detail": "missing: " + "; ".join(f"{v}: no runs on {', '.join(claim.tasks)}"
                                                  for v in variants)}
    results, missing, observed = [], [], []
    for a, b, tasks in parts:
        result, lack = _part(claim, inputs, a, b, step, reps, seed, tasks)
        missing += lack
        observed.append(result[1:] if result else None)
        if result:
            results.append({"interval": result[0], "a": a, "b": b, "tasks": tasks})
    if missing:
        detail = "missing: " + "; ".join(dict.fromkeys(missing))
        partial = _partial_evidence(claim, inputs, step, reps, seed)
        return {**row, "verdict": "not run", "decision": "not run", **to_decide(observed),
                "detail": detail + (f". Partial evidence, not a verdict: {partial}" if partial
                                    else "")}
    decision = _decide(claim, results, min_seeds)
    # the weakest part: the one whose interval reaches furthest to the wrong side
    sign = 1 if claim.rule.side == "above" else -1
    def reach(r):   # no interval (one seed) reaches furthest
        end = r["interval"].low if sign > 0 else r["interval"].high
        return sign * end if np.isfinite(end) else -np.inf

    weakest = min(results, key=reach)
    iv = weakest["interval"]
    verdict = decision
    short = [r for r in results if r["interval"].n < r["need"]]
    if decision == "inconclusive" and short:
        low_n = min(short, key=lambda r: r["interval"].n)
        verdict = f"inconclusive ({seeds_text(low_n['interval'].n)} < {low_n['need']})"
    horizon = _horizon(claim)
    if step is not None and horizon is not None and step < horizon:
        verdict += f" at {step_label(step)} (paper: {step_label(horizon)})"
    detail = "; ".join(
        f"{r['a']}{' vs ' + r['b'] if r['b'] else ''} on {'/'.join(r['tasks'])}: "
        f"{interval_text(r['interval'])}, n={seeds_text(r['interval'].n)} (minimum {r['need']}), "
        + (f"Holm p={r['p_holm']:.2g}, " if len(results) > 1 else f"p={r['p_holm']:.2g}, ")
        + r["verdict"] for r in results)
    if len(results) > 1:
        detail = (f"weakest part shown; Holm over {len(results)} parts (family-wise error "
                  f"{ALPHA:g}); " + detail)
    out = {**row, "value": iv.estimate, "ci_low": iv.low, "ci_high": iv.high, "n": iv.n,
           "method": iv.method, "magnitude": magnitude(claim.paper_value, iv.low, iv.high),
           "verdict": verdict, "decision": decision, "detail": detail}
    if decision == "inconclusive":
        out.update(to_decide(observed))
    return out


def seeds_text(n) -> str:
    """'1 seed', '3 seeds': the one way a verdict names its seed count."""
    return f"{n} seed{'s' if n != 1 else ''}"


def interval_text(iv):
    """'0.3 [0.1, 0.5]', or '0.3 (no interval)' where the seeds give none (one seed)."""
    if not (np.isfinite(iv.low) and np.isfinite(iv.high)):
        return f"{iv.estimate:.3g} (no interval)"
    return f"{iv.estimate:.3g} [{iv.low:.3g}, {iv.high:.3g}]"


def stats_method(statistic):
    return SMALL_SAMPLE[statistic]([np.array([0.0, 1.0])], [np.array([0.5, 2.0])]).method


def _partial_evidence(claim, inputs, step, reps, seed):
    """The statistic on the tasks that do have every run of a part, as text (or '')."""
    texts = []
    for a, b in claim.pairs:
        tasks = [t for t in claim.tasks
                 if not _part(claim, inputs, a, b, step, reps, seed, [t])[1]]
        if not tasks:
            continue
        groups = [[t] for t in tasks] if claim.per_task else [tasks]
        for group in groups:
            result, _ = _part(claim, inputs, a, b, step, reps, seed, group)
            if result:
                iv = result[0]
                texts.append(f"{a}{' vs ' + b if b else ''} on {'/'.join(group)} only: "
                             f"{interval_text(iv)}, n={seeds_text(iv.n)}")
    return "; ".join(texts)


def for_readings(claims, readings: dict) -> list:
    """The claims, and again, for each claim about a variant with other readings ({variant:
    [reading, ...]}, e.g. {"ebp": ["ebp-zprior"]}: EBP's two readings of H_Q's z), a copy per
    reading with that reading in the variant's place, its id suffixed "[reading]". A reading
    whose runs are absent reads "not run" like any claim."""
    import dataclasses

    out = []
    for claim in claims:
        out.append(claim)
        names = {v for pair in claim.pairs for v in pair if v is not None}
        for variant, others in (readings or {}).items():
            if variant not in names:
                continue
            for other in others:
                swap = lambda v, o=other: o if v == variant else v  # noqa: E731
                out.append(dataclasses.replace(
                    claim, id=f"{claim.id} [{other}]",
                    pairs=[(swap(t), None if b is None else swap(b)) for t, b in claim.pairs]))
    return out


def evaluate_claims(claims, inputs: Inputs, reps=2000, seed=0, min_seeds=MIN_SEEDS,
                    paper=None) -> pd.DataFrame:
    """The claims table (COLUMNS), one row per claim. min_seeds: analysis.min_seeds; paper: the
    paper's table for the power computation (None: observed effects only). reps, seed: unused
    since the verdicts' intervals are closed-form t-intervals; kept for the callers."""
    if not isinstance(min_seeds, int) or min_seeds < 2:
        raise ClaimsError(f"analysis.min_seeds must be an integer >= 2 (got {min_seeds!r})")
    tidy = select_runs(inputs.tidy) if len(inputs.tidy) else inputs.tidy
    inputs = Inputs(tidy, inputs.diagnostics, inputs.value_profiles, inputs.reference)
    rows = [evaluate_claim(c, inputs, reps, seed, min_seeds, paper) for c in claims]
    return pd.DataFrame(rows, columns=COLUMNS)


# ------------------------------------------------------------------------------ the table
def _num(value):
    return "" if value is None or (isinstance(value, float) and not np.isfinite(value)) \
        else f"{value:.3g}"


def write_claims_table(table: pd.DataFrame, out_prefix) -> None:
    """out_prefix.csv (every column), .md and .tex (id, where, statistic at step, value [CI],
    n and method, paper, magnitude, verdict, what would decide it; the claims' words and details
    below the Markdown table)."""
    from .io import write_csv, write_text
    from .tables import latex_escape, markdown_table

    write_csv(f"{out_prefix}.csv", table)
    header = ["claim", "where", "statistic (step)", "ours [95% CI]", "n, method", "paper",
              "vs paper", "verdict", "to decide"]
    rows = []
    for r in table.itertuples():
        ours = (f"{_num(r.value)} [{_num(r.ci_low)}, {_num(r.ci_high)}]"
                if np.isfinite(r.value) else "–")
        n = f"{int(r.n)} seeds, {r.method}" if np.isfinite(r.n) else r.method
        step = f"{r.statistic} ({r.at_step or '–'}; paper {r.paper_step or '–'})"
        decide = (f"{int(r.seeds_to_decide)} seeds, {r.core_hours_to_decide:,.0f} core-h"
                  if np.isfinite(r.seeds_to_decide) else ("see detail" if r.to_decide else "–"))
        rows.append([r.id, r.where, step, ours, n, str(r.paper_value), r.magnitude or "–",
                     f"**{r.verdict}**", decide])
    counts = table["decision"].value_counts()
    summary = ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS)
    details = "\n".join(
        f"- **{r.id}** — “{r.claim}” Rule: {r.rule}. {r.detail}"
        + (f" To decide: {r.to_decide}." if r.to_decide else "") for r in table.itertuples())
    note = ("Intervals: analysis/stats.py's t-intervals over per-seed values (method per row; "
            "coverage measured in benchmarks/measured/coverage.txt); n is the fewest seeds of "
            "any task and variant behind the row. 'vs paper': the paper's number inside our "
            "interval (consistent) or outside it. 'To decide': seeds per task and variant for "
            "80% power and the CPU core-hours of the missing runs at paper widths.")
    write_text(f"{out_prefix}.md",
               f"{markdown_table(header, rows)}\n\n{summary}.\n\n{note}\n\n{details}\n")
    lines = [r"\begin{tabular}{" + "l" * len(header) + "}", r"\toprule",
             " & ".join(header) + r" \\", r"\midrule"]
    for row in rows:
        lines.append(" & ".join(latex_escape(c.replace("**", "")) for c in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    write_text(f"{out_prefix}.tex", "\n".join(lines) + "\n")
