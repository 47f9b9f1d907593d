"""rule table_mechanism: EBP's Q-CVAE vs the actor per (task, variant), with intervals over
seeds (analysis.mechanism.mechanism_table): {experiment}_mechanism.{md,tex,csv}."""
import sys

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821
from wfutil import setup, write_sources  # noqa: E402

log = setup(snakemake)  # noqa: F821

import pandas as pd  # noqa: E402

from analysis.mechanism import mechanism_table  # noqa: E402

inp, p = snakemake.input, snakemake.params  # noqa: F821
summary = mechanism_table(pd.read_csv(inp.diagnostics), pd.read_csv(inp.tidy), p.prefix,
                          labels=dict(p.labels), reps=p.reps, seed=p.seed)
log.info("%d (task, variant) rows", len(summary))
write_sources(snakemake)  # noqa: F821
