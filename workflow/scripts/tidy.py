"""rule tidy: one experiment's runs -> results/tidy/{experiment}.csv (analysis.tidy.load_runs,
then the rows of the outside curve sets it shows, analysis.curves), _diagnostics.csv
(load_diagnostics), _value_profiles.csv (ToyEnv's value_profile.csv of every run, with variant
and seed) and _problems.txt (one line per skipped or flagged run). A run's folder may be inside
a bundle (analysis.io: bundle.zip!/runs/...): it is read in place."""
import io
import sys
from pathlib import Path

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821
from wfutil import setup  # noqa: E402

log = setup(snakemake)  # noqa: F821

import pandas as pd  # noqa: E402

import envs  # noqa: E402
from analysis.curves import load_curve_set, tidy_rows  # noqa: E402
from analysis.io import read_bytes, write_csv  # noqa: E402
from analysis.tidy import load_diagnostics, load_runs, write_problems  # noqa: E402

params = snakemake.params  # noqa: F821
records = list(params.records)
out = snakemake.output  # noqa: F821
problems = []
runs = load_runs(records, problems)
tasks = {t: envs.suite_of(t) for t in envs.TASKS}
experiment = snakemake.wildcards.experiment  # noqa: F821
outside = [tidy_rows(load_curve_set(d, tasks), experiment, params.tasks) for d in params.curves]
if outside:
    runs = pd.concat([runs] + outside, ignore_index=True)
write_csv(out.runs, runs)
diagnostics = load_diagnostics(records, problems)
write_csv(out.diagnostics, diagnostics)

profiles = []
for r in records:
    if r["task"] != "ToyEnv":
        continue
    path = Path(r["run_dir"]) / "value_profile.csv"
    try:
        frame = pd.read_csv(io.BytesIO(read_bytes(path)))
    except (OSError, pd.errors.ParserError, pd.errors.EmptyDataError) as err:
        problems.append(f"SKIPPED {path}: {err}")
        continue
    profiles.append(frame.assign(experiment=r["experiment"], task=r["task"],
                                 variant=r["variant"], algo=r["algo"], seed=r["seed"]))
columns = ["experiment", "task", "variant", "algo", "seed", "s", "value", "true_value"]
values = pd.concat(profiles, ignore_index=True)[columns] if profiles else pd.DataFrame(columns=columns)
write_csv(out.value_profiles, values)
write_problems(problems, out.problems)
log.info("%d records, %d evaluation rows, %d problem line(s)", len(records), len(runs),
         len(problems))
