"""rules figure_learning_curves / figure_ablation / figure_toy_profile / figure_q_values /
figure_mechanism: one
figure of one experiment (analysis.figures), pdf + png + the csv of the numbers drawn."""
import sys

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821
from wfutil import report_notes, setup, write_sources  # noqa: E402

log = setup(snakemake)  # noqa: F821

import pandas as pd  # noqa: E402

from analysis import figures  # noqa: E402
from analysis.style import set_overrides  # noqa: E402

p = snakemake.params  # noqa: F821
inp = snakemake.input  # noqa: F821
set_overrides(dict(p.styles))
labels, title = dict(p.labels), (p.title or None)
variants = list(p.variants)
tasks = [t for t in p.tasks]
if p.kind == "learning_curves":
    notes = figures.learning_curve_grid(pd.read_csv(inp.tidy), p.prefix, tasks=tasks,
                                        variants=variants, smooth_window=p.smooth_window,
                                        labels=labels, title=title)
elif p.kind == "ablation":
    notes = figures.ablation_figure(pd.read_csv(inp.tidy), p.prefix, variants, tasks=tasks,
                                    labels=labels, smooth_window=p.smooth_window, title=title)
elif p.kind == "toy_profile":
    values = pd.read_csv(inp.values)
    notes = figures.toy_value_profile(values[values["task"] == "ToyEnv"], p.prefix,
                                      variants=variants, labels=labels, title=title)
elif p.kind == "q_values":
    diagnostics = pd.read_csv(inp.diagnostics)
    notes = figures.q_value_evolution(diagnostics, p.prefix,
                                      tasks=[t for t in tasks if t != "ToyEnv"],
                                      variant=p.q_variant, smooth_window=p.smooth_window,
                                      title=title)
elif p.kind == "mechanism":
    ebps = [v for v in variants if v in p.ebp_variants]
    notes = figures.mechanism_figure(pd.read_csv(inp.diagnostics), p.prefix,
                                     tasks=[t for t in tasks if t != "ToyEnv"], variants=ebps,
                                     labels=labels, smooth_window=p.smooth_window, title=title)
else:
    raise ValueError(f"unknown figure kind {p.kind!r}")
report_notes(log, notes, p.kind)
write_sources(snakemake)  # noqa: F821
