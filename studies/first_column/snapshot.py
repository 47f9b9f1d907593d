"""The first-column study as it stands (studies/first_column/README.md): every run of the study's
variants under RESULTS/runs/<task>/{td3,ebp}/steps2000000-eval5000/ (finished, paused at a stage
or still running: the tables say which and how far each got) -> a copy of each run's small files
under studies/first_column/runs/ (commit them: checkpoints are not committed) and the study's
tables at 200K under studies/first_column/tables/. A run committed under studies/first_column/runs/
whose folder is gone from RESULTS (a fresh checkout) enters with its committed files. The workflow builds the same `gains` table
(`snakemake --cores 2 all --configfile studies/first_column/config.yaml`) once every run exists.

    python -m studies.first_column.snapshot [RESULTS]      (default results/paper)
"""
from __future__ import annotations

import sys
from pathlib import Path

import pandas as pd

HERE = Path(__file__).resolve().parent
BUDGET = "steps2000000-eval5000"
STEP = 200_000
VARIANTS = ("td3", "ebp")
TASKS = ["HalfCheetah-v5", "Ant-v5", "Hopper-v5", "Walker2d-v5", "Humanoid-v5",
         "BipedalWalker-v3", "InvertedDoublePendulum-v5", "InvertedPendulum-v5"]
PAPER = "tables/paper/gym_results.csv"


def snapshot(results="results/paper", out=HERE) -> pd.DataFrame:
    from analysis.gains import gains_table
    from analysis.snapshot import collect
    from analysis.tables import per_seed_table
    from analysis.tidy import load_runs

    def ours(found):
        return [r for r in found
                if r["variant"] in VARIANTS and Path(r["run_dir"]).parts[-2] == BUDGET]

    def key(record):
        return record["task"], record["variant"], record["seed"]

    records = ours(collect(results))
    # a run committed here whose folder is no longer under RESULTS (a fresh machine: the results
    # folder and its checkpoints are not in git) keeps its committed files as its record
    present = {key(r) for r in records}
    committed = [r for r in ours(collect(out)) if key(r) not in present]
    if not records and not committed:
        sys.exit(f"error: no run of {', '.join(VARIANTS)} under {results}/runs/*/*/{BUDGET} "
                 f"or {out}/runs")
    copied = [r for r in ours(collect(results, out)) if key(r) in present]  # copies their files
    tidy = load_runs(copied + committed)
    (out / "tables").mkdir(exist_ok=True)
    versions = dict(pd.read_csv(HERE / "v5_changes.csv").values)
    outside = pd.read_csv(HERE / "outside_td3.csv")
    gains_table(tidy, PAPER, TASKS, [STEP], out / "tables" / "first_column_gains",
                versions=versions, outside=outside)
    per_seed_table(tidy, out / "tables" / "first_column_per_seed")
    return tidy


if __name__ == "__main__":
    if len(sys.argv) > 2 or sys.argv[1:] and not Path(sys.argv[1]).is_dir():
        sys.exit(f"error: {' '.join(sys.argv[1:])!r} is not a results folder; usage: python -m "
                 "studies.first_column.snapshot [RESULTS] (default results/paper, which may be "
                 "missing: the committed runs alone)")
    tidy = snapshot(*sys.argv[1:2])
    print(f"{tidy.groupby(['task', 'variant', 'seed']).ngroups} runs summarised into "
          f"{HERE.relative_to(Path.cwd()) if HERE.is_relative_to(Path.cwd()) else HERE}")
