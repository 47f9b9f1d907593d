"""rule export: analysis.bundle.export_bundle of this config's local runs (filtered by the
config's `export:` block) into results/export/bundle.zip."""
import sys

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821
from wfutil import setup  # noqa: E402

log = setup(snakemake)  # noqa: F821

from analysis.bundle import export_bundle  # noqa: E402

p = snakemake.params  # noqa: F821
spec = dict(p.spec)
manifest = export_bundle(p.results, snakemake.output[0], configs=list(p.configs),  # noqa: F821
                         run_dirs=list(p.run_dirs), experiments=spec.get("experiments"),
                         licence=spec.get("licence", "MIT"))
log.info("%d runs, %d files, manifest id %s", len(manifest["runs"]), len(manifest["files"]),
         manifest["id"])
