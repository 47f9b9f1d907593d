"""What every workflow script shares: the repository on sys.path, logging to the rule's log."""
import logging
import sys
from pathlib import Path


def setup(snakemake):
    """Put the repository on sys.path and send logging, warnings and tracebacks to the log.
    Returns a logger."""
    repo = str(Path(snakemake.scriptdir).resolve().parents[1])  # workflow/scripts -> repo
    if repo not in sys.path:
        sys.path.insert(0, repo)
    handlers = [logging.StreamHandler(sys.stderr)]
    if snakemake.log:
        handlers.append(logging.FileHandler(snakemake.log[0], mode="w"))
    logging.basicConfig(level=logging.INFO, format="%(levelname)s %(name)s: %(message)s",
                        handlers=handlers, force=True)
    logging.captureWarnings(True)
    log = logging.getLogger(f"workflow.{snakemake.rule}")

    def excepthook(kind, value, tb):
        log.error("%s failed", snakemake.rule, exc_info=(kind, value, tb))
    sys.excepthook = excepthook
    return log


def report_notes(log, notes, what):
    """Missing data never stops a table or figure: each note is logged as a warning."""
    for note in notes or []:
        log.warning("%s: %s", what, note)


def write_sources(snakemake):
    """The provenance sidecar of the rule's output (analysis.provenance): PREFIX.sources.json
    beside PREFIX.md / .pdf, from the tidy tables among the rule's inputs."""
    import os

    from algorithms.io import git_commit
    from analysis.provenance import write_sidecar

    prefix = os.path.splitext(snakemake.output[0])[0]
    write_sidecar(prefix, list(snakemake.input), code_commit=git_commit())
