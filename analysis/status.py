"""Where a grid stands: per experiment and variant, how many runs are finished, running,
paused, stopped, failed, diverged or missing; the latest evaluation and an ETA of each running
run, from the speed its run.json records.

    python -m analysis.status RESULTS                              # every run found there
    python -m analysis.status [RESULTS] --configfile my.yaml [...]  # the config's plan, missing too
    make status [CONFIG=my.yaml]

Only reads: it works on a results folder still being written, on this machine or on a
cluster's shared storage. A run.json or eval.csv caught mid-write or corrupt is reported in one
line, never a traceback. The run.json fields (docs/design.md): status, steps_done, wall_s
(training wall-clock, resumes included), hyperparams.steps (the budget); a run stopped at a
stage writes status "paused" and "until" (its stage); a process heading for a stage writes "until"
while it runs, so its ETA is to the stage.
"""
import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

import yaml

from algorithms.run_identity import budget_tag  # the plan's own budget folder names
from algorithms.stages import recorded_state

REPO = Path(__file__).resolve().parents[1]
STATES = ("finished", "running", "paused", "stopped", "failed", "diverged", "unreadable",
          "missing")


# ------------------------------------------------------------------------------- one run
def read_run(seed_dir: Path) -> dict:
    """{state, record, detail} of one seed folder; never raises on what it finds there."""
    path = seed_dir / "run.json"
    try:
        text = path.read_text()
    except FileNotFoundError:
        return {"state": "missing", "record": None, "detail": ""}
    except OSError as error:
        return {"state": "unreadable", "record": None,
                "detail": f"run.json unreadable ({error.strerror or error})"}
    try:
        record = json.loads(text)
    except ValueError:
        return {"state": "unreadable", "record": None,
                "detail": "run.json is not valid JSON (caught mid-write, or corrupt)"}
    if not isinstance(record, dict):
        return {"state": "unreadable", "record": None, "detail": "run.json holds no record"}
    status = recorded_state(record)
    if status not in STATES:
        return {"state": "unreadable", "record": record,
                "detail": f"run.json has an unknown status {status!r}"}
    try:
        age = time.time() - path.stat().st_mtime
    except OSError:
        age = None
    run = {"state": status, "record": record, "detail": "", "age": age}
    if status == "running":
        run["evals"], run["eval_problem"] = evaluations(seed_dir)
    return run


def evaluations(seed_dir: Path):
    """([(step, mean return, wall_s)] of eval.csv's complete rows, problem or ""). A partial
    last line (a file caught mid-write) is skipped."""
    try:
        with open(seed_dir / "eval.csv", newline="") as f:
            rows = list(csv.reader(f))
    except FileNotFoundError:
        return [], "no eval.csv yet"
    except (OSError, csv.Error, UnicodeDecodeError):
        return [], "eval.csv unreadable"
    header = ["step", "return_mean", "return_std", "returns", "wall_s"]
    if not rows or rows[0] != header:
        return [], "eval.csv has no header (caught mid-write, or corrupt)"
    out = []
    for row in rows[1:]:
        try:
            if len(row) == len(header):
                out.append((int(row[0]), float(row[1]), float(row[4])))
        except ValueError:
            continue
    return out, "" if out else "no evaluation yet"


def _number(value):
    return value if isinstance(value, (int, float)) and not isinstance(value, bool) else None


def _hp(run, key):
    return _number(((run["record"] or {}).get("hyperparams") or {}).get(key))


def speed(run):
    """Steps per second between the last two evaluations from start_steps on (the random
    start steps run far faster than the updating ones), or None before there are two."""
    start = _hp(run, "start_steps") or 0
    rows = [r for r in run.get("evals", []) if r[0] >= start]
    if len(rows) < 2 or rows[-1][2] <= rows[-2][2]:
        return None
    return (rows[-1][0] - rows[-2][0]) / (rows[-1][2] - rows[-2][2])


def silent(run) -> bool:
    """Whether run.json has not been written for longer than three evaluation intervals take
    at the run's speed (and a minute): a process that died without a word (SIGKILL, a lost
    node) leaves its run "running"."""
    rate, every, age = speed(run), _hp(run, "eval_every"), run.get("age")
    return bool(age is not None and rate and every and age > 3 * every / rate + 60)


def stops_at(run):
    """The step a running run's process stops at: its stage (run.json "until", written while a
    process heading for a pause runs) or its budget."""
    return _number(run["record"].get("until")) or _hp(run, "steps")


def eta_seconds(run):
    """Seconds left of a running run to where it stops (stops_at) at its recent speed, less the
    time since run.json was written; None without a speed yet, or when the run has gone
    silent."""
    steps, rate, done = stops_at(run), speed(run), _number(run["record"].get("steps_done"))
    if steps is None or rate is None or done is None or silent(run):
        return None
    return max(0.0, (steps - done) / rate - (run.get("age") or 0.0))


def clock(seconds) -> str:
    if seconds is None:
        return "?"
    s = int(round(seconds))
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def describe(run: dict) -> str:
    """The detail of a run that is not finished or missing, one line."""
    record, state = run["record"] or {}, run["state"]
    steps = (record.get("hyperparams") or {}).get("steps")
    done = record.get("steps_done")
    if state == "running":
        evals = run.get("evals") or []
        evaluation = (f"eval {evals[-1][1]:.1f} at step {evals[-1][0]}" if evals
                      else run.get("eval_problem", ""))
        rate, age = speed(run), run.get("age")
        written = (f"no write for {clock(age)}, 3 evaluations' time: killed or stalled?"
                   if silent(run) else f"written {clock(age)} ago" if age is not None else "")
        stage = _number(record.get("until"))
        target = f"{done}/{stage} (stage; budget {steps})" if stage else f"{done}/{steps}"
        return (f"step {target}  {evaluation}  "
                f"{f'{rate:.1f} steps/s' if rate else 'speed ? (until two evaluations from start_steps on)'}"
                f"  ETA {clock(eta_seconds(run))}  ({written})")
    if state == "paused":
        return f"paused at stage {record.get('until', done)} of {steps} steps (no ETA)"
    if state == "stopped":
        info = record["interrupted"]
        return f"stopped by {info.get('signal')} at step {info.get('step')}; a rerun resumes it"
    if state == "failed":
        return f"failed at step {done}: {record.get('error', '?')}"
    if state == "diverged":
        info = record.get("divergence") or {}
        return info.get("message") or f"diverged at step {info.get('step', done)}"
    return run["detail"]


# ------------------------------------------------------------------------------- the runs
def found_runs(results: Path):
    """{(task, variant, budget): [seed folder]} of every seed folder under RESULTS/runs:
    runs/<task>/<variant>/<budget>/seed<S> and .../seeds<a>-<b>/seed<S>."""
    out = {}
    for pattern in ("runs/*/*/*/seed*", "runs/*/*/*/seeds*/seed*"):
        for seed_dir in results.glob(pattern):
            if seed_dir.is_dir() and seed_dir.name[4:].isdigit():
                task, variant, budget = seed_dir.relative_to(results).parts[1:4]
                out.setdefault((task, variant, budget), []).append(seed_dir)
    return out


def load_config(paths):
    """Several --configfile merged in order, key by key (as Snakemake merges them)."""
    def merge(into, new):
        for key, value in new.items():
            if isinstance(value, dict) and isinstance(into.get(key), dict):
                merge(into[key], value)
            else:
                into[key] = value
    cfg = {}
    for path in paths:
        try:
            data = yaml.safe_load(Path(path).read_text())
        except (OSError, yaml.YAMLError) as error:
            raise SystemExit(f"error: cannot read config {path}: "
                             f"{' '.join(str(error).split())}") from None
        if not isinstance(data, dict):
            raise SystemExit(f"error: config {path} is not a mapping")
        merge(cfg, data)
    import jsonschema

    schema = yaml.safe_load((REPO / "workflow/schemas/config.schema.yaml").read_text())
    best = jsonschema.exceptions.best_match(
        jsonschema.validators.validator_for(schema)(schema).iter_errors(cfg))
    if best is not None:
        where = ".".join(str(p) for p in best.absolute_path) or "(top level)"
        raise SystemExit(f"config error: {where}: {best.message}")
    return cfg



def planned_runs(cfg, results: Path):
    """[(experiment, variant, seed folder)] of the config's plan, by the workflow's rules
    (workflow/plan.py): a built-in's name or 'module:Class' needs no definition;
    variants with the same resolved settings share the first one's runs; the seeds of a
    (task, variant, budget) over all experiments, in groups of train.seeds_per_job."""
    for folder in cfg.get("plugins") or []:
        for where in (Path(folder), REPO / folder):
            if where.is_dir() and str(where.resolve()) not in sys.path:
                sys.path.insert(0, str(where.resolve()))
    from algorithms import registry

    variants = {n: dict(v) for n, v in (cfg.get("variants") or {}).items()}
    for e in cfg["experiments"].values():
        for name in e["variants"]:
            if name not in variants and (name in registry.ALGORITHMS or ":" in name):
                variants[name] = {"algo": name}
    unknown = [(en, n) for en, e in cfg["experiments"].items() for n in e["variants"]
               if n not in variants]
    if unknown:
        raise SystemExit(f"config error: experiment '{unknown[0][0]}': unknown variant "
                         f"'{unknown[0][1]}' (docs/config.md)")
    common = (cfg.get("train") or {}).get("set") or {}
    canonical, seen = {}, {}
    for name, v in variants.items():
        try:
            table = registry.defaults(v["algo"])
            hp = registry.resolve(v["algo"], {**{k: x for k, x in common.items() if k in table},
                                              **(v.get("set") or {})})
        except (ImportError, AttributeError, registry.ConfigError):
            hp = {**common, **(v.get("set") or {})}  # a plug-in not importable here
        key = json.dumps([v["algo"], hp], sort_keys=True, default=str)
        canonical[name] = seen.setdefault(key, name)
    k = int((cfg.get("train") or {}).get("seeds_per_job", 1))
    cells = {}
    for e in cfg["experiments"].values():
        for name in e["variants"]:
            for task in e["tasks"]:
                cell = (task, canonical[name], budget_tag(e["budget"]))
                cells.setdefault(cell, set()).update(e["seeds"])
    folder = {}
    for (task, variant, tag), seeds in cells.items():
        seeds = sorted(seeds)
        for i in range(0, len(seeds), k):
            group = seeds[i:i + k]
            base = results / "runs" / task / variant / tag
            if len(group) > 1:
                base = base / f"seeds{'-'.join(map(str, group))}"
            for s in group:
                folder[(task, variant, tag, s)] = base / f"seed{s}"
    return [(en, name, folder[(task, canonical[name], budget_tag(e["budget"]), s)])
            for en, e in cfg["experiments"].items() for name in e["variants"]
            for task in e["tasks"] for s in e["seeds"]]


# ------------------------------------------------------------------------------- report
def table(header, rows) -> str:
    widths = [max(len(str(x)) for x in col) for col in zip(header, *rows)]
    lines = [header] + rows
    return "\n".join("  ".join(str(x).ljust(w) if i < 2 else str(x).rjust(w)
                               for i, (x, w) in enumerate(zip(line, widths))).rstrip()
                     for line in lines)


def report(results: Path, cfg=None) -> str:
    if cfg is not None:
        planned = planned_runs(cfg, results)
        groups = [((e, v), d) for e, v, d in planned]
        header = ["experiment", "variant"]
    else:
        groups = [((variant, budget), d) for (_, variant, budget), dirs in
                  sorted(found_runs(results).items()) for d in sorted(dirs)]
        header = ["variant", "budget"]
    runs = {d: read_run(d) for _, d in groups}
    counts = {}
    for key, d in groups:
        row = counts.setdefault(key, dict.fromkeys(STATES, 0))
        row[runs[d]["state"]] += 1
    shown = [s for s in STATES if s != "missing" or cfg is not None]
    lines = [f"{results}: {len(runs)} runs"
             + (" planned by the config" if cfg is not None else
                " found (give --configfile to count the missing ones too)")]
    if cfg is not None and cfg.get("imports"):
        lines.append("note: runs the config takes from `imports:` bundles are not read here "
                     "and count as missing")
    if counts:
        lines.append(table(header + shown, [list(key) + [c[s] for s in shown]
                                            for key, c in counts.items()]))
    details, etas = [], []
    for d, run in runs.items():
        if run["state"] in ("finished", "missing"):
            continue
        where = d.relative_to(results) if d.is_relative_to(results) else d
        details.append(f"{run['state']:<10} {where}  {describe(run)}")
        if run["state"] == "running":
            etas.append(eta_seconds(run))
    lines += details
    total = {s: sum(c[s] for c in counts.values()) for s in shown}
    summary = ", ".join(f"{n} {s}" for s, n in total.items() if n)
    lines.append(f"in all: {summary or 'no runs'}"
                 + (f"; the running ones end in about {clock(max(etas))} (the slowest)"
                    if etas and None not in etas else ""))
    return "\n".join(lines)


def main(argv=None):
    parser = argparse.ArgumentParser(prog="python -m analysis.status",
                                     description="Where a grid stands (read only).")
    parser.add_argument("results", nargs="?",
                        help="the results folder (default: the config's `results:`)")
    parser.add_argument("--configfile", nargs="+", default=[],
                        help="the config(s) of the grid, merged in order as Snakemake does: "
                             "counts the missing runs of its plan")
    args = parser.parse_args(argv)
    cfg = load_config(args.configfile) if args.configfile else None
    if args.results is None and cfg is None:
        parser.exit(2, "error: give a results folder, or --configfile (see --help)\n")
    results = Path(args.results if args.results is not None
                   else str(cfg.get("results", "results")).rstrip("/") or ".")
    if not results.is_dir() and (cfg is None or results.exists()):
        parser.exit(2, f"error: {results} is not a folder\n")
    text = report(results, cfg)
    try:
        print(text)
    except BrokenPipeError:  # `| head`: the reader left; no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())


if __name__ == "__main__":
    main()
