"""rule report: one self-contained HTML page of the results folder (analysis.report)."""
import sys
from pathlib import Path

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821
from wfutil import setup  # noqa: E402

log = setup(snakemake)  # noqa: F821

from analysis.report import build_report  # noqa: E402

p = snakemake.params  # noqa: F821
# local runs, and the runs the config takes from bundles (read in place)
runs = sorted(Path(p.results).glob("runs/**/run.json")) + list(p.imported)
page = build_report(snakemake.output[0], p.results, dict(p.layout), dict(p.config), runs,  # noqa: F821
                    captions_path=p.captions)
log.info("report %s: %d runs", page, len(runs))
