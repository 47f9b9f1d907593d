"""rule table_hyperparameters: Table all_hyper from the registry (every algorithm's HYPERPARAMS,
and the evaluation protocol's loop settings; never typed)."""
import sys

sys.path.insert(0, snakemake.scriptdir)  # noqa: F821
from wfutil import setup, write_sources  # noqa: E402

log = setup(snakemake)  # noqa: F821

from algorithms import registry  # noqa: E402
from analysis.tables import hyperparameter_table  # noqa: E402

# the protocol's loop settings are rows of the table too; checkpointing and test hooks are not
PROTOCOL = ("steps", "eval_every", "eval_episodes", "buffer_size", "action_repeat", "reward_noise")
protocol = {key: registry.LOOP_HYPERPARAMS[key] for key in PROTOCOL}
p = snakemake.params  # noqa: F821
sys.path[:0] = [path for path in p.plugin_paths if path not in sys.path]
algos = list(registry.ALGORITHMS) + list(p.plugins)  # the eight and the config's plug-ins
defaults = {algo: {**registry.hyperparams(algo), **protocol} for algo in algos}
labels = {**{a: registry.display_name(a) for a in algos}, **dict(p.labels)}
hyperparameter_table(defaults, snakemake.params.prefix, labels=labels)  # noqa: F821
log.info("hyperparameters of %s", ", ".join(defaults))
write_sources(snakemake)  # noqa: F821
