"""rule table_runtime: analysis.tables.runtime_table from the runs' run.json and the train
rule's benchmark files (wall-clock, throughput, projected 2M-step hours, peak memory)."""
import sys

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821
from wfutil import report_notes, setup, write_sources  # noqa: E402

log = setup(snakemake)  # noqa: F821

from analysis.tables import runtime_table  # noqa: E402

p = snakemake.params  # noqa: F821
problems = []
runtime_table(list(p.records), dict(p.benchmarks), p.prefix, p.paper, labels=dict(p.labels),
              problems=problems, paper_width_speeds=p.paper_width_speeds)
report_notes(log, problems, "runtime table")
write_sources(snakemake)  # noqa: F821
