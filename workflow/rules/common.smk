# Snakemake glue of the workflow: the one plan of the config (workflow/plan.py: validation,
# runs, seed groups, outputs), wildcard patterns and the rules' input and param functions.
# See docs/workflow.md for the config format and every choice made here.
import os
import re
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version

min_version("9.0")

REPO = Path(workflow.basedir).resolve()
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from analysis.names import QCVAE_ALGOS  # noqa: E402
from workflow import results_lock  # noqa: E402
from workflow.plan import Plan, PlanError, repo_path  # noqa: E402


def config_error(message):
    """Stop before any job runs, with one line (no traceback)."""
    sys.exit(f"config error: {message}")


def _use_conda():
    try:
        from snakemake.settings.types import DeploymentMethod

        return DeploymentMethod.CONDA in workflow.deployment_settings.deployment_method
    except (ImportError, AttributeError, TypeError):
        return False


# python of the train jobs: the interpreter running snakemake (the venv's), so the `python`
# on PATH does not matter; with --use-conda the rule's environment's python
PYTHON = "python" if _use_conda() else sys.executable
ENV = "../envs/benchmark.yaml"

# the recorded runs are audited in the main process, not in every job's own parse (SLURM:
# thousands)
try:
    PLAN = Plan(config, audit_records=workflow.is_main_process)
except PlanError as err:
    config_error(err)
RESULTS = PLAN.root
K = PLAN.k

# one workflow per results folder (workflow/results_lock.py): a real run only (not -n, --lint,
# --unlock), in the main process (jobs get --no-hooks), before any job is scheduled or any
# output deleted
onstart:
    try:
        results_lock.hold(RESULTS)
    except results_lock.ResultsInUse as err:
        config_error(err)


def _alternatives(names):
    return "|".join(re.escape(n) for n in sorted(names, key=len, reverse=True))


WILDCARD_TASK = _alternatives({key[0] for key in PLAN.cells}) or "NONE"
WILDCARD_VARIANT = _alternatives({key[1] for key in PLAN.cells}) or "NONE"
WILDCARD_EXPERIMENT = _alternatives(PLAN.experiments) or "NONE"
SLOTS = [f"s{i}" for i in range(K)]
# the group's folder: seed{s0} for one seed, seeds{s0}-{s1}-... for several
_GROUP = "seed{s0}" if K == 1 else f"seeds{'-'.join(f'{{{s}}}' for s in SLOTS)}"


def _slot_pattern(i):
    """Output path of the i-th seed of a group, with one wildcard per seed of the group (every
    output names every wildcard, as snakemake requires)."""
    base = f"{RESULTS}/runs/{{task}}/{{variant}}/{{budget}}"
    if K == 1:
        return f"{base}/seed{{s0}}"
    return f"{base}/{_GROUP}/seed{{{SLOTS[i]}}}"


TRAIN_FILES = ("eval.csv", "diagnostics.csv", "run.json")
TRAIN_OUTPUTS = [f"{_slot_pattern(i)}/{name}" for i in range(K) for name in TRAIN_FILES]
TRAIN_BENCHMARK = f"{RESULTS}/benchmarks/train/{{task}}/{{variant}}/{{budget}}/{_GROUP}.tsv"
TRAIN_LOG = f"{RESULTS}/logs/train/{{task}}/{{variant}}/{{budget}}/{_GROUP}.log"


def _group_seeds(wildcards):
    return [int(wildcards[s]) for s in SLOTS]


def train_argument(name):
    """A param function of the train rule: argument `name` of the plan's Plan.train_arguments."""
    def get(wildcards):
        key = (wildcards.task, wildcards.variant, wildcards.budget)
        if key not in PLAN.cells:
            raise WorkflowError(f"no run {'/'.join(key)} in the config")
        return PLAN.train_arguments(*key, tuple(_group_seeds(wildcards)))[name]
    return get


def train_stage_marker(wildcards):
    """The group's stage marker when the plan wrote one (a paused run to go on), else none."""
    key = (wildcards.task, wildcards.variant, wildcards.budget)
    marker = PLAN.stage_marker(*key, tuple(_group_seeds(wildcards)))
    return [marker] if os.path.exists(marker) else []


def train_resources():
    res = {"mem_mb": PLAN.train["mem_mb"], "runtime": PLAN.train["runtime"]}
    if PLAN.train["gpu"]:
        res["gpu"] = PLAN.train["gpu"]
    if PLAN.train["gres"]:
        res["gres"] = PLAN.train["gres"]
    return res


TRAIN_RESOURCES = train_resources()


# --------------------------------------------------------------------- analysis rule inputs
def output_prefix(wildcards, output):
    """results/tables/x.md -> results/tables/x (analysis/ writes PREFIX.md, .tex, ...)."""
    return os.path.splitext(output[0])[0]


def results_prefix(wildcards, output):
    """results/tables/E_results_vs_paper.md -> results/tables/E_results."""
    return output_prefix(wildcards, output).removesuffix("_vs_paper")


def of_experiment(method):
    """An input or param function: the plan's `method` for the job's experiment."""
    def get(wildcards):
        return method(wildcards.experiment)
    return get


tidy_inputs = of_experiment(PLAN.run_files)
tidy_records = of_experiment(PLAN.records)
tidy_curves = of_experiment(PLAN.curve_descriptors)
tidy_curve_files = of_experiment(PLAN.curve_files)
runtime_inputs = of_experiment(PLAN.runtime_inputs)
runtime_paper = of_experiment(PLAN.runtime_paper)
paper_results = of_experiment(PLAN.paper_results)
gains_inputs = of_experiment(PLAN.gains_inputs)
experiment_benchmarks = of_experiment(PLAN.benchmark_files)
experiment_labels = of_experiment(lambda e: PLAN.labels([e]))


def experiment_value(key):
    return of_experiment(lambda e: PLAN.experiments[e][key])


def settings_inputs(wildcards):
    return PLAN.settings_inputs()


def settings_variants(wildcards):
    return PLAN.settings_variants()


def pooled_tidy(kind):
    return [PLAN.tidy_table(e) for e in PLAN.pool(kind)]


REFERENCE_SCORES = repo_path(PLAN.analysis["reference_scores"])
PYTHONPATH = ":".join([str(REPO)] + PLAN.plugin_paths)
CLAIMS_FILE = PLAN.claims_file
FIGURE_PARAMS = dict(
    variants=experiment_value("analysis_variants"),
    tasks=experiment_value("tasks"),
    labels=experiment_labels,
    title=experiment_value("description"),
    smooth_window=PLAN.analysis["smooth_window"],
    styles=PLAN.analysis["styles"],
)
