"""A study still under way, as it stands: whatever runs exist under RESULTS/runs (finished or
not; the tables say which) -> a copy of every run's small files under OUT/runs (commit them: the
machine may be lost before the study ends, and checkpoints are not committed) and, per budget
folder, a results table and learning curves. The workflow builds the same tables once every
run of a config has finished.

    python -m analysis.snapshot results/readings studies/readings

(EBP's mechanism study has its own, `python -m analysis.mechanism`, built on `collect`.)
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from algorithms.io import write_atomic

RUN_FILES = ("eval.csv", "diagnostics.csv", "run.json", "value_profile.csv")


def collect(results, out=None, experiment_of=lambda budget: budget) -> list[dict]:
    """analysis.tidy records of every seed folder under RESULTS/runs/<task>/<variant>/<budget>/
    that holds an eval.csv; with `out`, each run's small files are copied (atomically) to
    OUT/runs/... as well, unless the copy there has gone further (a larger steps_done: the run
    started over on another machine), which is then kept and recorded instead.
    experiment_of(budget folder) names the record's experiment."""
    import envs

    results = Path(results)
    records = []
    for run_dir in sorted(results.glob("runs/*/*/*/seed*")):
        task, variant, budget = run_dir.parts[-4:-1]
        if not (run_dir / "eval.csv").is_file():
            continue
        try:
            algo = json.loads((run_dir / "run.json").read_text()).get("algo", variant)
        except (OSError, ValueError):
            algo = variant
        records.append({"experiment": experiment_of(budget), "suite": envs.suite_of(task),
                        "task": task, "variant": variant, "algo": algo,
                        "seed": int(run_dir.name[4:]), "run_dir": str(run_dir)})
        if out is None:
            continue
        copy_dir = Path(out) / "runs" / task / variant / budget / run_dir.name
        ahead, behind = steps_done(copy_dir), steps_done(run_dir)
        if ahead is not None and (behind is None or ahead > behind):
            # e.g. a run started over on a new machine: the copy is the further one, and the
            # same run (deterministic on CPU) reaches it again; never overwrite it with less
            print(f"kept {copy_dir} (step {ahead}) over {run_dir} (step {behind}): the copy has "
                  "gone further", file=sys.stderr)
            records[-1]["run_dir"] = str(copy_dir)
            continue
        for name in RUN_FILES:
            if (run_dir / name).is_file():
                data = (run_dir / name).read_bytes()
                write_atomic(copy_dir / name, lambda f, data=data: f.write(data), mode="wb")
    return records


def steps_done(run_dir: Path):
    """run.json's steps_done of a seed folder, or None when it has none readable."""
    try:
        return int(json.loads((Path(run_dir) / "run.json").read_text())["steps_done"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def snapshot(results, out) -> list[dict]:
    """Per budget folder: OUT/<budget>_results.{md,tex,csv} at the budget's last step,
    OUT/<budget>_per_seed.{md,csv} (every run's last and best return) and
    OUT/<budget>_learning_curves.{pdf,png,csv}."""
    from . import figures
    from .tables import per_seed_table, results_table
    from .tidy import load_runs

    records = collect(results, out)
    tidy = load_runs(records)
    for budget in sorted({r["experiment"] for r in records}):
        t = tidy[tidy["experiment"] == budget]
        steps = int(budget.split("-")[0].removeprefix("steps"))
        variants, tasks = list(dict.fromkeys(t["variant"])), list(dict.fromkeys(t["task"]))
        results_table(t, steps=[steps], variants=variants, tasks=tasks,
                      out_prefix=Path(out) / f"{budget}_results")
        per_seed_table(t, Path(out) / f"{budget}_per_seed")
        figures.learning_curve_grid(t, Path(out) / f"{budget}_learning_curves", tasks=tasks,
                                    variants=variants)
    return records


def main(argv, snapshot_fn=snapshot, prog="analysis.snapshot", example="results/readings studies/readings"):
    """The command line of a snapshot: PROG RESULTS OUT; one error line on bad arguments."""
    if len(argv) != 2:
        sys.exit(f"usage: python -m {prog} RESULTS OUT (e.g. {example})")
    if not Path(argv[0], "runs").is_dir():
        sys.exit(f"error: {argv[0]} has no runs/ folder")
    done = snapshot_fn(argv[0], argv[1])
    print(f"{len(done)} runs summarised into {argv[1]}")


if __name__ == "__main__":
    main(sys.argv[1:])
