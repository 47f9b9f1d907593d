"""rules table_results / table_results_vs_paper: analysis.tables.results_table (mean ± std over
seeds at the experiment's results_steps; with params.paper also ours vs the paper's)."""
import shutil
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821
from wfutil import setup, write_sources  # noqa: E402

log = setup(snakemake)  # noqa: F821

import pandas as pd  # noqa: E402

from analysis.tables import results_table  # noqa: E402

p = snakemake.params  # noqa: F821
inputs = snakemake.input  # noqa: F821
paper = inputs.paper if "paper" in inputs.keys() else None
tidy = pd.read_csv(inputs.tidy)
args = dict(steps=p.steps, variants=p.variants, tasks=p.tasks, labels=dict(p.labels),
            expected_seeds=list(p.seeds))
if paper is None:
    results_table(tidy, out_prefix=p.prefix, **args)
else:
    # results_table writes PREFIX.{md,tex,csv} and PREFIX_vs_paper.{md,csv}: the first three
    # belong to rule table_results, so write into a scratch folder and keep the comparison
    with tempfile.TemporaryDirectory(dir=Path(p.prefix).parent) as scratch:
        prefix = Path(scratch) / Path(p.prefix).name
        cells = results_table(tidy, out_prefix=prefix, paper_ref=paper, **args)
        for ext in ("md", "csv"):
            shutil.move(f"{prefix}_vs_paper.{ext}", f"{p.prefix}_vs_paper.{ext}")
    log.info("%d (task, step, variant) cells in both ours and the paper's",
             len(cells.attrs.get("vs_paper", [])))
write_sources(snakemake)  # noqa: F821
