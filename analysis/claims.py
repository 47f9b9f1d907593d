"""The paper's empirical claims as computed verdicts (tables/paper/claims.yaml, docs/claims.md).

Each claim names a statistic, the comparison it rests on, and a rule; `evaluate_claims` computes,
from whatever runs a config made, one row per claim: the statistic, its stratified-bootstrap 95%
interval (rliable, seeded), the paper's number, and the verdict:

- supported / contradicted: the interval lies wholly on the claim's side of the rule's
  threshold / wholly on the other side;
- inconclusive: the interval contains the threshold;
- not run: a run the comparison needs is missing or does not reach the claim's step (the row
  names what is missing).

Statistics (per task, over the seeds of each variant; the bootstrap resamples seeds within
each task, as rliable's StratifiedBootstrap does):

- average_gain: 100 * (mean over tasks of mean(target) / mean(baseline) - 1), in %; this
  definition reproduces all six gains the paper quotes from its own table (docs/claims.md);
- probability_of_improvement: rliable's P(target > baseline) over the tasks;
- normalised_score: the mean over tasks of (return - random) / (reference max - random), with
  tables/paper/reference_scores.csv (random policy = 0, the paper's best = 1);
- diagnostic_gap: the mean over a run's diagnostics rows of column a - column b (e.g.
  q_cvae_max - q_actor), averaged over seeds and tasks; `window: late` takes only the run's
  last quarter of rows (LATE_FRACTION; the paper's "in the later stages of training");
- value_error_gap: ToyEnv, mean |Q(s, pi(s)) - V_pi(s)| over the state grid of the baseline
  minus the target's (V_pi: the learned policy's own discounted return from s, rolled out).

A claim over several comparisons (`pairs`, or `per_task: true`) holds only when every part
does: supported when every part is supported, contradicted when any part is, inconclusive
otherwise; its row shows the weakest part.

Runs: for each (task, variant) the runs of one experiment are used, the one with the longest
budget (ties: more seeds, then the experiment's name), so runs of different budgets never mix.
`step: N` uses each run's evaluation at step N; `step: final` the last step every run of the
comparison reaches (the row says which).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd
import yaml

from .names import step_label

SCHEMA_VERSION = 1
STATISTICS = ("average_gain", "probability_of_improvement", "normalised_score",
              "diagnostic_gap", "value_error_gap")
VERDICTS = ("supported", "contradicted", "inconclusive", "not run")
CONFIDENCE = 0.95
CLAIM_KEYS = {"id", "words", "where", "statistic", "target", "baseline", "pairs", "variant",
              "tasks", "step", "paper_step", "paper_value", "rule", "per_task", "columns", "window",
              "notes"}
WINDOWS = ("whole", "late")     # diagnostic_gap: all of a run's diagnostics rows, or its last quarter
LATE_FRACTION = 0.25
COLUMNS = ["id", "claim", "where", "comparison", "statistic", "at_step", "paper_step", "value",
           "ci_low", "ci_high", "paper_value", "rule", "verdict", "detail"]


class ClaimsError(ValueError):
    """A malformed claims file; the message is one line naming the claim and the fault."""


# ------------------------------------------------------------------------------ the claims file
@dataclass
class Rule:
    """supported when the interval lies `side` ("above" or "below") the threshold."""
    side: str
    threshold: float

    def text(self, unit=""):
        other = "below" if self.side == "above" else "above"
        return (f"supported if the 95% CI lies {self.side} {self.threshold:g}{unit}, "
                f"contradicted if {other}, else inconclusive")

    def verdict(self, low, high):
        if not (np.isfinite(low) and np.isfinite(high)):
            return "inconclusive"
        above, below = low > self.threshold, high < self.threshold
        if self.side == "above":
            return "supported" if above else "contradicted" if below else "inconclusive"
        return "supported" if below else "contradicted" if above else "inconclusive"


@dataclass
class Claim:
    id: str
    words: str
    where: str
    statistic: str
    tasks: list
    step: object                  # an int or "final"
    rule: Rule
    pairs: list = field(default_factory=list)   # [(target, baseline)] or [(variant, None)]
    paper_step: object = None
    paper_value: object = None
    per_task: bool = False
    columns: tuple = ("q_cvae_max", "q_actor")
    window: str = "whole"

    def comparison(self):
        parts = [f"{a} vs {b}" if b else a for a, b in self.pairs]
        return f"{'; '.join(parts)} on {', '.join(self.tasks)}"


def _fail(claim_id, message):
    raise ClaimsError(f"claims file: claim '{claim_id}': {message}")


def parse_claims(data, suites: dict) -> list[Claim]:
    """The claims file's content (a dict) -> Claims; `suites` maps a suite name to its tasks,
    so `tasks: gym` means every Gym task. Raises ClaimsError (one line) on any fault."""
    if not isinstance(data, dict) or data.get("schema") != SCHEMA_VERSION:
        raise ClaimsError(f"claims file: 'schema' must be {SCHEMA_VERSION}")
    items = data.get("claims")
    if not isinstance(items, list) or not items:
        raise ClaimsError("claims file: 'claims' must be a non-empty list")
    claims, seen = [], set()
    for item in items:
        cid = item.get("id") if isinstance(item, dict) else None
        if not isinstance(cid, str) or not cid:
            raise ClaimsError(f"claims file: every claim needs an 'id' (got {item!r:.60})")
        if cid in seen:
            _fail(cid, "duplicate id")
        seen.add(cid)
        unknown = set(item) - CLAIM_KEYS
        if unknown:
            _fail(cid, f"unknown key(s) {', '.join(sorted(unknown))}; valid: "
                       f"{', '.join(sorted(CLAIM_KEYS))}")
        for key in ("words", "where", "statistic", "tasks", "step", "rule"):
            if key not in item:
                _fail(cid, f"missing '{key}'")
        stat = item["statistic"]
        if stat not in STATISTICS:
            _fail(cid, f"unknown statistic '{stat}'; known: {', '.join(STATISTICS)}")
        tasks = item["tasks"]
        tasks = list(suites[tasks]) if isinstance(tasks, str) and tasks in suites else tasks
        if not isinstance(tasks, list) or not tasks or not all(isinstance(t, str) for t in tasks):
            _fail(cid, f"'tasks' must be a suite ({', '.join(suites)}) or a list of tasks")
        step = item["step"]
        if not (step == "final" or (isinstance(step, int) and step > 0)):
            _fail(cid, f"'step' must be a positive integer or 'final' (got {step!r})")
        rule = item["rule"]
        if (not isinstance(rule, dict) or rule.get("side") not in ("above", "below")
                or not isinstance(rule.get("threshold"), (int, float))):
            _fail(cid, "'rule' must be {side: above|below, threshold: number}")
        if "pairs" in item:
            pairs = item["pairs"]
            if (not isinstance(pairs, list) or not pairs
                    or not all(isinstance(p, list) and len(p) == 2 for p in pairs)):
                _fail(cid, "'pairs' must be a list of [target, baseline]")
            pairs = [tuple(p) for p in pairs]
        elif stat in ("normalised_score", "diagnostic_gap"):
            if "variant" not in item:
                _fail(cid, f"statistic '{stat}' needs 'variant'")
            pairs = [(item["variant"], None)]
        else:
            if "target" not in item or "baseline" not in item:
                _fail(cid, f"statistic '{stat}' needs 'target' and 'baseline' (or 'pairs')")
            pairs = [(item["target"], item["baseline"])]
        if stat in ("normalised_score", "diagnostic_gap") and any(b for _, b in pairs):
            _fail(cid, f"statistic '{stat}' compares no baseline; give 'variant'")
        columns = tuple(item.get("columns", ("q_cvae_max", "q_actor")))
        if len(columns) != 2:
            _fail(cid, "'columns' must be two diagnostics columns [a, b] (statistic a - b)")
        window = item.get("window", "whole")
        if window not in WINDOWS:
            _fail(cid, f"'window' must be one of {', '.join(WINDOWS)} (got {window!r})")
        if "window" in item and stat != "diagnostic_gap":
            _fail(cid, "'window' applies only to statistic 'diagnostic_gap'")
        claims.append(Claim(id=cid, words=str(item["words"]).strip(), where=str(item["where"]),
                            statistic=stat, tasks=tasks, step=step,
                            rule=Rule(rule["side"], float(rule["threshold"])), pairs=pairs,
                            paper_step=item.get("paper_step"), paper_value=item.get("paper_value"),
                            per_task=bool(item.get("per_task", False)), columns=columns,
                            window=window))
    return claims


def load_claims(path, suites: dict) -> list[Claim]:
    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except (OSError, yaml.YAMLError) as err:
        raise ClaimsError(f"claims file {path}: {str(err).splitlines()[0]}") from None
    return parse_claims(data, suites)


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


def _runs_at(tidy, variant, tasks, step):
    """{task: {seed: return at step}} and the missing parts (text)."""
    out, missing = {}, []
    for task in tasks:
        rows = tidy[(tidy["variant"] == variant) & (tidy["task"] == task)]
        if rows.empty:
            missing.append(f"{variant} on {task}: no runs")
            continue
        at = rows[rows["step"] == step]
        at = at[np.isfinite(at["return"].astype(float))]
        if at.empty:
            missing.append(f"{variant} on {task}: runs end at step {int(rows['step'].max())}, "
                           f"before {step}")
            continue
        out[task] = dict(zip(at["seed"].astype(int), at["return"].astype(float)))
    return out, missing


def _final_step(tidy, variants, tasks):
    """The last step every run of the variants on the tasks reaches (None: some have no runs)."""
    rows = tidy[tidy["variant"].isin(variants) & tidy["task"].isin(tasks)]
    if rows.empty:
        return None
    ends = rows.groupby(["task", "variant", "seed"])["step"].max()
    return int(ends.min())


def _matrix(per_task: dict, tasks):
    """{task: {seed: value}} -> (runs x tasks) matrix of the lowest-numbered n seeds per task,
    n = the smallest seed count (rliable needs a rectangle), and the seed count used."""
    n = min(len(per_task[t]) for t in tasks)
    cols = [[per_task[t][s] for s in sorted(per_task[t])[:n]] for t in tasks]
    return np.array(cols, dtype=float).T, n


# ------------------------------------------------------------------------------ the statistics
def average_gain(x, y):
    """Eq. of the paper's 'average performance gain': 100 * (mean over tasks of
    mean_runs(x) / mean_runs(y) - 1). x, y: (runs x tasks)."""
    return np.array([100.0 * (np.mean(x.mean(axis=0) / y.mean(axis=0)) - 1.0)])


def mean_over_tasks(x):
    return np.array([x.mean(axis=0).mean()])


def gap_of_means(x, y):
    """mean(y) - mean(x) over runs and tasks (the baseline's error minus the target's)."""
    return np.array([y.mean(axis=0).mean() - x.mean(axis=0).mean()])


def interval(arrays, func, reps, seed):
    """Point estimate and stratified-bootstrap 95% percentile interval of func(*arrays) with
    rliable (np.random.seed(seed) right before the call: rliable's own random_state does not
    seed its bootstrap, reference-notes)."""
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
    return _value_errors(inputs, variant, claim.tasks)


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


FUNCTIONS = {"average_gain": average_gain, "normalised_score": mean_over_tasks,
             "diagnostic_gap": mean_over_tasks, "value_error_gap": gap_of_means}
UNITS = {"average_gain": " %"}


def _part(claim, inputs, target, baseline, step, reps, seed, tasks):
    """One comparison: (value, low, high, seeds used, missing)."""
    sub = Claim(**{**claim.__dict__, "tasks": tasks})
    x, missing = _run_values(sub, inputs, target, step)
    y, missing_y = _run_values(sub, inputs, baseline, step) if baseline else ({}, [])
    missing += missing_y
    if missing:
        return None, missing
    xm, n = _matrix(x, tasks)
    if baseline:
        ym, m = _matrix(y, tasks)
        k = min(n, m)   # rliable resamples the arrays with the same run indices
        xm, ym, n = xm[:k], ym[:k], k
    if n == 0:
        return None, [f"{target}: no seeds"]
    if claim.statistic == "probability_of_improvement":
        from rliable import metrics
        func, arrays = metrics.probability_of_improvement, (xm, ym)
    else:
        func = FUNCTIONS[claim.statistic]
        arrays = (xm, ym) if baseline else (xm,)
    value, low, high = interval(arrays, func, reps, seed)
    return (value, low, high, n), []


def evaluate_claim(claim: Claim, inputs: Inputs, reps=2000, seed=0) -> dict:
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
           "value": np.nan, "ci_low": np.nan, "ci_high": np.nan}
    if step is None and not whole_run:
        return {**row, "verdict": "not run",
                "detail": "missing: " + "; ".join(f"{v}: no runs on {', '.join(claim.tasks)}"
                                                  for v in variants)}
    parts = [(a, b, tasks) for a, b in claim.pairs
             for tasks in ([[t] for t in claim.tasks] if claim.per_task else [claim.tasks])]
    results, missing = [], []
    for a, b, tasks in parts:
        result, lack = _part(claim, inputs, a, b, step, reps, seed, tasks)
        missing += lack
        if result:
            value, low, high, n = result
            results.append((claim.rule.verdict(low, high), value, low, high, n, a, b, tasks))
    if missing:
        detail = "missing: " + "; ".join(dict.fromkeys(missing))
        partial = _partial_evidence(claim, inputs, step, reps, seed)
        return {**row, "verdict": "not run",
                "detail": detail + (f". Partial evidence, not a verdict: {partial}" if partial
                                    else "")}
    verdicts = [r[0] for r in results]
    verdict = ("supported" if all(v == "supported" for v in verdicts) else
               "contradicted" if "contradicted" in verdicts else "inconclusive")
    # the weakest part: the one whose interval reaches furthest to the wrong side
    sign = 1 if claim.rule.side == "above" else -1
    weakest = min(results, key=lambda r: sign * (r[2] if sign > 0 else r[3]))
    _, value, low, high, _, _, _, _ = weakest
    detail = "; ".join(
        f"{a}{' vs ' + b if b else ''} on {'/'.join(t)}: {v:.3g} [{lo:.3g}, {hi:.3g}], "
        f"{n} seeds, {verd}" for verd, v, lo, hi, n, a, b, t in results)
    if len(results) > 1:
        detail = "weakest part shown; " + detail
    return {**row, "value": value, "ci_low": low, "ci_high": high, "verdict": verdict,
            "detail": detail}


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
                value, low, high, n = result
                texts.append(f"{a}{' vs ' + b if b else ''} on {'/'.join(group)} only: "
                             f"{value:.3g} [{low:.3g}, {high:.3g}], {n} seeds")
    return "; ".join(texts)


def evaluate_claims(claims, inputs: Inputs, reps=2000, seed=0) -> pd.DataFrame:
    tidy = select_runs(inputs.tidy) if len(inputs.tidy) else inputs.tidy
    inputs = Inputs(tidy, inputs.diagnostics, inputs.value_profiles, inputs.reference)
    rows = [evaluate_claim(c, inputs, reps, seed) for c in claims]
    return pd.DataFrame(rows, columns=COLUMNS)


# ------------------------------------------------------------------------------ the table
def _num(value):
    return "" if value is None or (isinstance(value, float) and not np.isfinite(value)) \
        else f"{value:.3g}"


def write_claims_table(table: pd.DataFrame, out_prefix) -> None:
    """out_prefix.csv (every column), .md and .tex (id, where, statistic at step, value [CI],
    paper, verdict; the claims' words and details below the Markdown table)."""
    from .io import write_csv, write_text
    from .tables import latex_escape, markdown_table

    write_csv(f"{out_prefix}.csv", table)
    header = ["claim", "where", "statistic (step)", "ours [95% CI]", "paper", "verdict"]
    rows = []
    for r in table.itertuples():
        ours = (f"{_num(r.value)} [{_num(r.ci_low)}, {_num(r.ci_high)}]"
                if np.isfinite(r.value) else "–")
        step = f"{r.statistic} ({r.at_step or '–'}; paper {r.paper_step or '–'})"
        rows.append([r.id, r.where, step, ours, str(r.paper_value), f"**{r.verdict}**"])
    counts = table["verdict"].value_counts()
    summary = ", ".join(f"{counts.get(v, 0)} {v}" for v in VERDICTS)
    details = "\n".join(f"- **{r.id}** — “{r.claim}” Rule: {r.rule}. {r.detail}"
                        for r in table.itertuples())
    write_text(f"{out_prefix}.md", f"{markdown_table(header, rows)}\n\n{summary}.\n\n{details}\n")
    lines = [r"\begin{tabular}{llllll}", r"\toprule",
             " & ".join(header) + r" \\", r"\midrule"]
    for row in rows:
        lines.append(" & ".join(latex_escape(c.replace("**", "")) for c in row) + r" \\")
    lines += [r"\bottomrule", r"\end{tabular}"]
    write_text(f"{out_prefix}.tex", "\n".join(lines) + "\n")
