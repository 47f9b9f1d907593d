"""The claims file (tables/paper/claims.yaml, docs/claims.md): its schema, parsed into Claims
with one-line errors. Kept free of numpy's statistics stack so the workflow's plan checks a
claims file without importing scipy (analysis/claims.py computes the verdicts)."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import yaml

SCHEMA_VERSION = 1
STATISTICS = ("average_gain", "probability_of_improvement", "normalised_score",
              "diagnostic_gap", "value_error_gap", "late_slope_gap")
CLAIM_KEYS = {"id", "words", "where", "statistic", "target", "baseline", "pairs", "variant",
              "tasks", "step", "paper_step", "paper_value", "rule", "per_task", "columns", "window",
              "notes"}
WINDOWS = ("whole", "late")     # diagnostic_gap: all of a run's diagnostics rows, or its last quarter


class ClaimsError(ValueError):
    """A malformed claims file; the message is one line naming the claim and the fault."""



@dataclass
class Rule:
    """supported when the interval lies `side` ("above" or "below") the threshold."""
    side: str
    threshold: float

    def text(self, unit=""):
        other = "below" if self.side == "above" else "above"
        return (f"supported if the 95% CI lies {self.side} {self.threshold:g}{unit} (Holm over "
                f"a claim's parts), contradicted if {other}, else inconclusive")

    def verdict(self, low, high):
        if not (math.isfinite(low) and math.isfinite(high)):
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
