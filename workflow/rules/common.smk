# Helpers of the workflow: config validation and the plan (which runs, which outputs).
# See docs/workflow.md for the config format and every choice made here.
import json
import os
import re
import shlex
import sys
from pathlib import Path

from snakemake.exceptions import WorkflowError
from snakemake.utils import min_version, validate

min_version("9.0")

REPO = Path(workflow.basedir).resolve()
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import envs  # noqa: E402
from algorithms import registry  # noqa: E402
from analysis.io import split_bundle_path  # noqa: E402
from analysis.names import QCVAE_ALGOS  # noqa: E402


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

# ------------------------------------------------------------------------ the output kinds
# Tables and figures an experiment can feed. Pooled figures pool every experiment that lists
# them (one panel per suite: Gym, PyBullet, DMControl in the paper).
TABLE_KINDS = {
    "results": "mean ± std over seeds at results_steps (Table tab:mojoco_res)",
    "results_vs_paper": "our results beside the paper's (needs paper_results)",
    "runtime": "wall-clock, throughput and memory per variant (Table tab:consumer_time)",
    "mechanism": "EBP's Q-CVAE vs the actor, latent use, returns and cost (docs/ebp_mechanism.md)",
    "mechanism_vs_default": "each EBP reading minus the reference one (ebp), paired by seed",
}
FIGURE_KINDS = {
    "learning_curves": "one panel per task, one curve per variant",
    "ablation": "ablation curves on the experiment's tasks, one row",
    "toy_profile": "ToyEnv state value Q(s, pi(s)) over S (needs ToyEnv)",
    "q_values": "EBP's Q values of Q-CVAE samples and of the actor vs step",
    "mechanism": "EBP's mechanism diagnostics (support spread, anchor vs actor, latent KL)",
}
POOLED_FIGURE_KINDS = {
    "probability_of_improvement": "rliable P(target > baseline), one panel per suite",
    "aggregate_metrics": "rliable median / IQM / mean of normalised scores per suite",
    "performance_profiles": "rliable score distributions per suite",
    "sample_efficiency": "rliable IQM of normalised scores vs step with 95% CIs, per suite",
}
TABLE_EXT = ["md", "tex", "csv"]
TABLE_EXT_OF = {"results_vs_paper": ["md", "csv"], "mechanism_vs_default": ["md", "csv"]}
FIGURE_EXT = ["pdf", "png", "csv"]
BUDGET_KEYS = ("steps", "eval_every", "start_steps", "eval_episodes")
TOY = "ToyEnv"


def config_error(message):
    """Stop before any job runs, with one line (no traceback)."""
    sys.exit(f"config error: {message}")


def _known(items):
    return ", ".join(map(str, items))


# ------------------------------------------------------------------------------- validation
def _schema_message(error):
    where = ".".join(str(p) for p in error.absolute_path) or "(top level)"
    return f"{where}: {error.message}"


def validate_schema(cfg):
    """snakemake.utils.validate (fills the schema's defaults); its multi-line report is
    replaced by the best-matching error in one line."""
    schema = REPO / "workflow" / "schemas" / "config.schema.yaml"
    try:
        validate(cfg, schema=str(schema))
    except WorkflowError:
        import jsonschema
        import yaml

        with open(schema) as f:
            spec = yaml.safe_load(f)
        cls = jsonschema.validators.validator_for(spec)
        best = jsonschema.exceptions.best_match(cls(spec).iter_errors(cfg))
        config_error(_schema_message(best) if best is not None else "does not match "
                     f"{schema.relative_to(REPO)}")


def _algo_defaults(algo):
    """The registry's keys of `algo`, or None while its module does not import yet."""
    try:
        return registry.defaults(algo)
    except (ImportError, AttributeError, registry.ConfigError):
        return None  # a plug-in not installed here: its runs must come from bundles


def check_overrides(where, algo, overrides, budget=False):
    """Every key known to the algorithm, every value of the right type (registry.resolve).
    steps and eval_every come from an experiment's budget only (budget=True)."""
    for key in overrides:
        if key in ("steps", "eval_every") and not budget:
            config_error(f"{where}: '{key}' belongs in an experiment's budget, not in `set`")
    if _algo_defaults(algo) is None:
        return None  # the module is being written: keys are checked once it imports
    try:
        return registry.resolve(algo, overrides)
    except registry.ConfigError as err:
        config_error(f"{where}: {err}")


def _as_list(value):
    return value if isinstance(value, list) else [value]


def _results_root(cfg):
    root = str(cfg.get("results", "results")).rstrip("/")
    return root or "."


def repo_path(path):
    """Config paths of inputs (the paper's tables) are relative to the repository."""
    p = Path(path)
    return str(p if p.is_absolute() else REPO / p)


class Plan:
    """The config expanded: runs (one per variant x task x budget x seed group) and outputs."""

    def __init__(self, cfg):
        validate_schema(cfg)
        self.cfg = cfg
        self.root = _results_root(cfg)
        self.plugin_paths = self._plugin_paths(cfg.get("plugins") or [])
        self.train = {"threads": 1, "seeds_per_job": 1, "device": "auto", "mem_mb": 4000,
                      "runtime": 1440, "gpu": 0, "gres": "", "set": {}, **cfg.get("train", {})}
        self.analysis = {"smooth_window": 1, "last_k": 1, "target": "ebp", "poi_reps": 2000,
                         "aggregate_reps": 50000, "profile_reps": 2000, "seed": 0,
                         "reference_scores": "tables/paper/reference_scores.csv",
                         "hyperparameter_labels": {}, "styles": {}, **cfg.get("analysis", {})}
        self.k = int(self.train["seeds_per_job"])
        self.sources, self.bundles, self.curves = {}, [], {}  # filled by _load_imports / _curves
        self.uninstalled = {}  # plug-in variants whose code is not here: {name: import error}
        # names first (cheap), then hyperparameters (imports the algorithms, i.e. torch)
        self._check_variant_names()
        self._check_experiments()
        self._check_variants()
        self._build_runs()
        if workflow.is_main_process:  # not in every job's own parse (SLURM: thousands)
            self._check_recorded_runs()
        self._check_pools()
        self._load_imports()
        self._load_curves()

    @staticmethod
    def _plugin_paths(paths):
        """The config's `plugins:` folders (relative to the working directory, else to the
        repository), put on
        sys.path here and on PYTHONPATH in every job, so a plug-in need not be installed."""
        out = []
        for path in paths:
            folder = Path(path).resolve()
            if not folder.is_dir() and (REPO / path).is_dir():
                folder = (REPO / path).resolve()  # e.g. the repository's own examples/
            if not folder.is_dir():
                config_error(f"plugins: '{path}' is not a folder (relative to the working "
                             f"directory, {Path.cwd()}, or to the repository)")
            out.append(str(folder))
            if str(folder) not in sys.path:
                sys.path.insert(0, str(folder))
        return out

    def plugins(self):
        """The plug-in algorithms ('package.module:Class') the variants name."""
        return sorted({v["algo"] for n, v in self.variants.items()
                       if v["algo"] not in registry.ALGORITHMS and n not in self.uninstalled})

    # -- variants
    def _check_variant_names(self):
        self.variants = {}
        for name, spec in self.cfg["variants"].items():
            algo = spec["algo"]
            if algo not in registry.ALGORITHMS:
                try:  # a plug-in, 'package.module:Class' (docs/own_algorithm.md)
                    registry.agent_class(algo)
                except registry.ConfigError as err:
                    if ":" not in algo or not self.cfg.get("imports"):
                        config_error(f"variant '{name}': {err}")
                    # not installed here: allowed when bundles hold all its runs (checked
                    # once they are open, _load_imports)
                    self.uninstalled[name] = str(err)
            self.variants[name] = {"algo": algo, "set": dict(spec.get("set") or {}),
                                   "label": spec.get("label")}

    def _check_variants(self):
        for name, v in self.variants.items():
            check_overrides(f"variant '{name}'", v["algo"], v["set"])
        # train.set: each key applies to the algorithms that have it; a key no importable
        # algorithm knows is a typo
        common = dict(self.train["set"] or {})
        for key in common:
            if key in ("steps", "eval_every"):
                config_error(f"train.set: '{key}' belongs in an experiment's budget")
        tables = {a: _algo_defaults(a) for a in sorted({v["algo"] for v in self.variants.values()})}
        known = [t for t in tables.values() if t is not None]
        for key in common:
            if known and not any(key in t for t in known) and len(known) == len(tables):
                config_error(f"train.set: unknown hyperparameter '{key}'; no algorithm of the "
                             f"variants has it")
        self.common_set = common
        self.algo_tables = tables
        # identical definitions train once: the first variant with the same resolved
        # hyperparameters owns the runs (its name is in the run path)
        self.canonical, seen = {}, {}
        for name, v in self.variants.items():
            key = json.dumps([v["algo"], self.variant_hp(name)], sort_keys=True, default=str)
            self.canonical[name] = seen.setdefault(key, name)

    def variant_hp(self, name):
        """train.set (where the algorithm has the key) + the variant's set, resolved when the
        algorithm's module imports (else the raw overrides)."""
        v = self.variants[name]
        table = self.algo_tables.get(v["algo"]) if hasattr(self, "algo_tables") else None
        merged = {k: val for k, val in self.common_set.items() if table is None or k in table}
        merged.update(v["set"])
        if table is None:
            return merged
        return check_overrides(f"variant '{name}' (with train.set)", v["algo"], merged)

    def label(self, variant, experiment=None):
        if experiment is not None and variant in self.experiments[experiment]["labels"]:
            return self.experiments[experiment]["labels"][variant]
        if variant not in self.variants:
            return self.curve_label(variant)
        v = self.variants[variant]
        if v["label"]:
            return v["label"]
        if variant in registry.DISPLAY_NAMES:
            return registry.DISPLAY_NAMES[variant]
        if v["algo"] not in registry.ALGORITHMS and variant not in self.uninstalled:
            return registry.display_name(v["algo"])  # a plug-in: its DISPLAY_NAME
        return variant

    def labels(self, experiments):
        out = {}
        for e in experiments:
            for v in self.experiments[e]["analysis_variants"]:
                out.setdefault(v, self.label(v, e))
        return out

    # -- experiments
    def _check_experiments(self):
        self.experiments = {}
        for name, spec in self.cfg["experiments"].items():
            where = f"experiment '{name}'"
            for v in spec["variants"]:
                if v not in self.variants:
                    config_error(f"{where}: unknown variant '{v}'; defined variants: "
                                 f"{_known(self.variants)}")
            for t in spec["tasks"]:
                if t not in envs.TASKS:
                    config_error(f"{where}: unknown task '{t}'; known tasks: {_known(envs.TASKS)}")
            if not spec["seeds"]:
                config_error(f"{where}: empty seed list")
            budget = dict(spec["budget"])
            tables = list(spec.get("tables") or [])
            figures = list(spec.get("figures") or [])
            for t in tables:
                if t not in TABLE_KINDS:
                    config_error(f"{where}: unknown table '{t}'; known tables: {_known(TABLE_KINDS)}")
            for f in figures:
                if f not in FIGURE_KINDS and f not in POOLED_FIGURE_KINDS:
                    config_error(f"{where}: unknown figure '{f}'; known figures: "
                                 f"{_known(list(FIGURE_KINDS) + list(POOLED_FIGURE_KINDS))}")
            for key, value in (spec.get("labels") or {}).items():
                if key not in spec["variants"]:
                    config_error(f"{where}: label for '{key}', which is not one of its variants")
            steps = budget["steps"]
            results_steps = list(spec.get("results_steps") or [steps])
            for s in results_steps:
                if s > steps or (s % budget["eval_every"] and s != steps):
                    config_error(f"{where}: results step {s} is not an evaluation step of the "
                                 f"budget (0, multiples of eval_every {budget['eval_every']}, "
                                 f"or steps {steps})")
            if "results_vs_paper" in tables and not spec.get("paper_results"):
                config_error(f"{where}: table 'results_vs_paper' needs paper_results "
                             "(e.g. tables/paper/gym_results.csv)")
            for key in ("paper_results", "runtime_paper"):
                if spec.get(key) and not Path(repo_path(spec[key])).is_file():
                    config_error(f"{where}: {key} file '{spec[key]}' does not exist")
            for kind, what in (("mechanism" in figures, "figure 'mechanism'"),
                               ("mechanism" in tables, "table 'mechanism'"),
                               ("mechanism_vs_default" in tables, "table 'mechanism_vs_default'")):
                if kind and not any(self.variants[v]["algo"] in QCVAE_ALGOS
                                    for v in spec["variants"]):
                    config_error(f"{where}: {what} needs an ebp or ebp_ddpg variant")
            if "toy_profile" in figures and TOY not in spec["tasks"]:
                config_error(f"{where}: figure 'toy_profile' needs the task {TOY}")
            q_variant = spec.get("q_variant")
            if "q_values" in figures:
                ebps = [v for v in spec["variants"]
                        if self.variants[v]["algo"] in QCVAE_ALGOS]
                if q_variant is None:
                    if not ebps:
                        config_error(f"{where}: figure 'q_values' needs an ebp or ebp_ddpg variant")
                    q_variant = ebps[0]
                elif q_variant not in spec["variants"]:
                    config_error(f"{where}: q_variant '{q_variant}' is not one of its variants")
            self.experiments[name] = {
                "description": spec.get("description", ""), "variants": list(spec["variants"]),
                "tasks": list(spec["tasks"]), "seeds": list(spec["seeds"]), "budget": budget,
                "tables": tables, "figures": figures, "labels": dict(spec.get("labels") or {}),
                "results_steps": results_steps, "paper_results": spec.get("paper_results"),
                "runtime_paper": spec.get("runtime_paper"), "q_variant": q_variant}
        targets = self.analysis["target"]
        targets = [targets] if isinstance(targets, str) else list(targets)
        if any("probability_of_improvement" in e["figures"] for e in self.experiments.values()):
            for target in targets:
                if target not in self.variants:
                    config_error(f"analysis.target '{target}' is not a defined variant")

    # -- runs
    @staticmethod
    def budget_tag(budget):
        """The budget in the run path: runs of one variant with different budgets never collide."""
        tag = f"steps{budget['steps']}-eval{budget['eval_every']}"
        if budget.get("start_steps") is not None:
            tag += f"-start{budget['start_steps']}"
        if budget.get("eval_episodes") is not None:
            tag += f"-ep{budget['eval_episodes']}"
        return tag

    def _build_runs(self):
        # cell = (task, canonical variant, budget tag) -> algo, overrides, seeds (union over
        # the experiments that use it)
        self.cells = {}
        for ename, e in self.experiments.items():
            tag = self.budget_tag(e["budget"])
            for v in e["variants"]:
                canon = self.canonical[v]
                algo = self.variants[canon]["algo"]
                overrides = dict(self.variant_hp(canon))
                for key in BUDGET_KEYS[1:]:
                    if e["budget"].get(key) is not None:
                        overrides[key] = e["budget"][key]
                overrides.pop("steps", None)
                if self.algo_tables.get(algo) is not None:
                    check_overrides(f"experiment '{ename}', variant '{v}'", algo,
                                    {**overrides, "steps": e["budget"]["steps"]}, budget=True)
                    defaults = {k: entry[0] for k, entry in self.algo_tables[algo].items()}
                    # pass only what differs from the registry default: short command lines
                    overrides = {k: val for k, val in overrides.items()
                                 if k not in defaults or val != defaults[k]}
                for task in e["tasks"]:
                    cell = self.cells.setdefault((task, canon, tag), {
                        "algo": algo, "overrides": overrides, "steps": e["budget"]["steps"],
                        "seeds": set()})
                    cell["seeds"].update(e["seeds"])
        self.groups = {}     # (task, canon, tag) -> [tuple of seeds]
        self.seed_dirs = {}  # (task, canon, tag, seed) -> folder
        for key, cell in self.cells.items():
            seeds = sorted(cell["seeds"])
            if len(seeds) % self.k:
                task, canon, tag = key
                config_error(f"train.seeds_per_job = {self.k} does not divide the {len(seeds)} "
                             f"seeds of variant '{canon}' on {task} ({tag}); use a divisor")
            groups = [tuple(seeds[i:i + self.k]) for i in range(0, len(seeds), self.k)]
            self.groups[key] = groups
            for g in groups:
                for s in g:
                    self.seed_dirs[key + (s,)] = self.seed_dir(*key, g, s)

    def _check_recorded_runs(self):
        """Reads each planned run's run.json once, for the two states in which Snakemake would
        take a run's outputs as done when they are not what the config asks (docs/workflow.md,
        "Finished runs are checked against the config"):
        - a run that ended (finished or diverged) with other settings than its variant asks
          now (the variant's `set` edited, or a default changed since): its numbers would be
          tabled under settings they were not made with, so the plan stops, naming the first
          such run and the setting, and nothing is deleted;
        - a run stopped by a signal after Snakemake forgot its job (its shell died first:
          docs/checkpoint.md, "Stopping one job by hand"): status "running" with an
          `interrupted` record, which a resumed process never carries; it would never
          resume, so the plan warns."""
        from analysis.bundle import hyperparam_difference, recorded_hyperparams

        stopped, contradicting = [], []
        for (task, canon, tag, _seed), seed_dir in self.seed_dirs.items():
            try:
                record = json.loads(Path(seed_dir, "run.json").read_text())
            except (OSError, ValueError):
                continue
            if not isinstance(record, dict):
                continue
            if record.get("status") == "running" and isinstance(record.get("interrupted"), dict):
                stopped.append((seed_dir, record["interrupted"]))
            cell = self.cells[(task, canon, tag)]
            table = self.algo_tables.get(cell["algo"])
            recorded = record.get("hyperparams")
            if (record.get("status") not in ("finished", "diverged") or table is None
                    or not isinstance(recorded, dict)):
                continue
            if record.get("algo") != cell["algo"]:
                contradicting.append((seed_dir, canon, f"its algorithm is {record.get('algo')} "
                                                       f"there, {cell['algo']} here"))
                continue
            # keys the registry no longer knows cannot be asked for: not compared
            known = {k: v for k, v in recorded.items() if k in table}
            # steps is the path's; start_steps and eval_episodes are there only when the
            # budget sets them, so they are compared (the overrides hold the budget's)
            diff = hyperparam_difference(cell["algo"], recorded_hyperparams(cell["algo"], known),
                                         cell["overrides"], ignore=("steps",))
            if diff:
                contradicting.append((seed_dir, canon, diff))
        if contradicting:
            where, canon, diff = contradicting[0]
            variants = sorted({c[1] for c in contradicting})
            more = (f"; {len(contradicting)} runs of variant(s) {_known(variants)} in all"
                    if len(contradicting) > 1 else "")
            config_error(f"{where}/run.json ended with other settings than variant '{canon}' "
                         f"asks now: {diff} (there: the run, here: the config){more}. Nothing "
                         "is trained or deleted. To keep using the run, give the variant its "
                         "value; to train the new setting beside it, give that a new variant "
                         "name; to replace it, move the run's folder away")
        if stopped:
            where, info = stopped[0]
            more = f" and {len(stopped) - 1} more" if len(stopped) > 1 else ""
            print(f"warning: {len(stopped)} run(s) stopped by a signal look finished to "
                  f"Snakemake and will not resume: {where} ({info.get('signal')} at step "
                  f"{info.get('step')}){more}; delete their run.json (the checkpoint stays) "
                  "and rerun to resume them (docs/checkpoint.md)", file=sys.stderr)

    def group_dir(self, task, variant, tag, group):
        base = f"{self.root}/runs/{task}/{variant}/{tag}"
        return base if len(group) == 1 else f"{base}/seeds{'-'.join(map(str, group))}"

    def seed_dir(self, task, variant, tag, group, seed):
        return f"{self.group_dir(task, variant, tag, group)}/seed{seed}"

    def group_name(self, group):
        return f"seed{group[0]}" if len(group) == 1 else f"seeds{'-'.join(map(str, group))}"

    def records(self, experiment):
        """The analysis's records (analysis.tidy): one per (variant, task, seed) of the
        experiment, its variant the experiment's name for it, its run_dir the shared run."""
        e = self.experiments[experiment]
        tag = self.budget_tag(e["budget"])
        out = []
        for v in e["variants"]:
            canon = self.canonical[v]
            for task in e["tasks"]:
                for s in e["seeds"]:
                    record = {"experiment": experiment, "suite": envs.suite_of(task),
                              "task": task, "variant": v, "algo": self.variants[v]["algo"],
                              "seed": s, "run_dir": self.seed_dirs[(task, canon, tag, s)],
                              "source": "local"}
                    source = self.sources.get((task, canon, tag, s))
                    if source is not None and source.kind == "bundle":
                        record.update(run_dir=source.run.location, source=source.label)
                        if source.max_step is not None:
                            record["max_step"] = source.max_step
                    out.append(record)
        return out

    def run_files(self, experiment, names=("eval.csv", "diagnostics.csv", "run.json")):
        """The files the analysis of an experiment reads: a local run's files, or the bundle
        that holds the run (read in place)."""
        out = set()
        for r in self.records(experiment):
            inside = split_bundle_path(r["run_dir"])
            if inside:
                out.add(inside[0])
            else:
                out.update(f"{r['run_dir']}/{n}" for n in names)
        return sorted(out)

    # -- runs from bundles (analysis/bundle.py, docs/results.md)
    def _load_imports(self):
        """Open and check every bundle of `imports`, then decide for each planned run whether
        a source (the local folder or a bundle) already holds it: those never train."""
        from analysis.bundle import BundleError, PlannedRun, check_variants, choose_sources
        from analysis.bundle import open_bundle

        self.sources, self.bundles = {}, []
        paths = list(self.cfg.get("imports") or [])
        prefer = list(self.cfg.get("import_prefer") or [])
        for name in prefer:
            if name != "local" and name not in paths:
                config_error(f"import_prefer: '{name}' is neither 'local' nor one of imports "
                             f"({_known(paths) or 'none'})")
        if not paths:
            return
        try:
            self.bundles = [open_bundle(p) for p in paths]
            known = {n: (v["algo"], self.variant_hp(n)) for n, v in self.variants.items()
                     if self.algo_tables.get(v["algo"]) is not None}
            check_variants(self.bundles, known)
            planned = []
            for (task, canon, tag), cell in self.cells.items():
                partial = self.algo_tables.get(cell["algo"]) is None
                if partial and canon not in self.uninstalled:
                    continue
                # a plug-in not installed here: matched on the settings the config states
                hp = ({**cell["overrides"], "steps": cell["steps"]} if partial else
                      registry.resolve(cell["algo"], {**cell["overrides"], "steps": cell["steps"]}))
                for seed in sorted(cell["seeds"]):
                    key = (task, canon, tag, seed)
                    planned.append(PlannedRun(key, self.seed_dirs[key], task, canon,
                                              cell["algo"], hp, seed, partial=partial))
            self.sources = choose_sources(planned, self.bundles, prefer,
                                          bool(self.cfg.get("import_longer_budgets")))
        except BundleError as err:
            config_error(str(err))
        for p in planned:
            if p.partial and p.key not in self.sources:
                config_error(f"variant '{p.variant}': {self.uninstalled[p.variant]}; and no "
                             f"bundle of imports holds its run on {p.task}, seed {p.seed}")

    def imported_run_jsons(self):
        """run.json of every run the config takes from a bundle (bundle!/member paths)."""
        return sorted({f"{s.run.location}/run.json" for s in self.sources.values()
                       if s.kind == "bundle"})

    def imported(self, task, variant, tag, group):
        """True when every seed of the group comes from a bundle: no train job for it."""
        return all(getattr(self.sources.get((task, variant, tag, s)), "kind", None) == "bundle"
                   for s in group)

    # -- curves from elsewhere (analysis/curves.py)
    def _load_curves(self):
        from analysis.curves import CurvesError, load_curve_set

        self.curves = {}
        tasks = {t: envs.suite_of(t) for t in envs.TASKS}
        for path in self.cfg.get("curves") or []:
            try:
                c = load_curve_set(Path(path) if Path(path).is_file() else repo_path(path), tasks)
            except CurvesError as err:
                config_error(str(err))
            if c.name in self.curves:
                config_error(f"curves: two curve sets are named '{c.name}'")
            self.curves[c.name] = c
        for ename, e in self.experiments.items():
            e["curve_variants"] = []
            for name in self.cfg["experiments"][ename].get("curves") or []:
                if name not in self.curves:
                    config_error(f"experiment '{ename}': unknown curve set '{name}'; defined: "
                                 f"{_known(self.curves) or 'none (top-level curves)'}")
                found = self.curves[name].variants(e["tasks"])
                if not found:
                    config_error(f"experiment '{ename}': curve set '{name}' has no rows on its "
                                 f"tasks ({_known(e['tasks'])})")
                clash = [v for v in found if v in self.variants]
                if clash:
                    config_error(f"experiment '{ename}': curve variant '{clash[0]}' is also a "
                                 "variant of the config")
                e["curve_variants"] += found
            e["analysis_variants"] = e["variants"] + e["curve_variants"]

    def curve_label(self, variant):
        algorithm, name = variant.rsplit("@", 1)
        return self.curves[name].label(algorithm)

    def benchmark_files(self, experiment):
        """{variant: [benchmark TSVs of the processes that trained its runs]}."""
        e = self.experiments[experiment]
        tag = self.budget_tag(e["budget"])
        out = {}
        for v in e["variants"]:
            canon = self.canonical[v]
            for task in e["tasks"]:
                for g in self.groups[(task, canon, tag)]:
                    if not set(g) & set(e["seeds"]):
                        continue
                    if self.imported(task, canon, tag, g):  # the bundle's own processes
                        for s in g:
                            where = self.sources[(task, canon, tag, s)].run.benchmark_location
                            if where and where not in out.get(v, []):
                                out.setdefault(v, []).append(where)
                    else:
                        out.setdefault(v, []).append(self.benchmark(task, canon, tag, g))
        return out

    def benchmark(self, task, variant, tag, group):
        return f"{self.root}/benchmarks/train/{task}/{variant}/{tag}/{self.group_name(group)}.tsv"

    # -- pooled figures
    def pool(self, kind):
        return [e for e, spec in self.experiments.items() if kind in spec["figures"]]

    def _check_pools(self):
        for kind in POOLED_FIGURE_KINDS:
            owner = {}
            for e in self.pool(kind):
                for r in self.records(e):
                    key = (r["suite"], r["task"], r["variant"], r["seed"])
                    if owner.setdefault(key, (e, r["run_dir"]))[1] != r["run_dir"]:
                        config_error(f"figure '{kind}': experiments '{owner[key][0]}' and '{e}' "
                                     f"both pool {r['variant']} seed {r['seed']} on {r['task']} "
                                     "with different budgets")

    # -- outputs
    def tidy_files(self, experiment):
        base = f"{self.root}/tidy/{experiment}"
        return [f"{base}.csv", f"{base}_diagnostics.csv", f"{base}_value_profiles.csv",
                f"{base}_problems.txt"]

    def table_files(self):
        base = f"{self.root}/tables"
        out = [f"{base}/hyperparameters.{x}" for x in TABLE_EXT]
        out += [f"{base}/claims.{x}" for x in TABLE_EXT]
        for e, spec in self.experiments.items():
            for kind in spec["tables"]:
                ext = TABLE_EXT_OF.get(kind, TABLE_EXT)
                out += [f"{base}/{e}_{kind}.{x}" for x in ext]
        return out

    def figure_files(self):
        base = f"{self.root}/figures"
        out = []
        for e, spec in self.experiments.items():
            for kind in spec["figures"]:
                if kind in FIGURE_KINDS:
                    out += [f"{base}/{e}_{kind}.{x}" for x in FIGURE_EXT]
        for kind in POOLED_FIGURE_KINDS:
            if self.pool(kind):
                out += [f"{base}/{kind}.{x}" for x in FIGURE_EXT]
        return out

    def report_layout(self):
        """The report's sections: per experiment its tables and figures (path prefixes), then
        the pooled figures and the config-wide tables, in the config's order."""
        tables, figures = f"{self.root}/tables", f"{self.root}/figures"
        out = {}
        for e, spec in self.experiments.items():
            out[e] = {"description": spec["description"],
                      "tables": [f"{tables}/{e}_{k}" for k in spec["tables"]],
                      "figures": [f"{figures}/{e}_{k}" for k in spec["figures"]
                                  if k in FIGURE_KINDS]}
        pooled = [f"{figures}/{k}" for k in POOLED_FIGURE_KINDS if self.pool(k)]
        if pooled:
            out["pooled"] = {"description": "rliable figures pooled over the experiments that "
                             "list them, one panel per suite", "tables": [], "figures": pooled}
        out["all experiments"] = {"description": "", "figures": [],
                                  "tables": [f"{tables}/claims", f"{tables}/hyperparameters"]}
        return out

    # -- export (rule export)
    def export_spec(self):
        spec = {"experiments": None, "variants": None, "tasks": None, "seeds": None,
                "licence": "MIT",
                **(self.cfg.get("export") or {})}
        for e in spec["experiments"] or []:
            if e not in self.experiments:
                config_error(f"export.experiments: unknown experiment '{e}'; defined: "
                             f"{_known(self.experiments)}")
        return spec

    def _export_records(self):
        spec = self.export_spec()
        for e in spec["experiments"] or list(self.experiments):
            for r in self.records(e):
                if r["source"] != "local":
                    continue  # a run imported from a bundle travels in that bundle
                if spec["variants"] and r["variant"] not in spec["variants"]:
                    continue
                if spec["tasks"] and r["task"] not in spec["tasks"]:
                    continue
                if spec["seeds"] is not None and r["seed"] not in spec["seeds"]:
                    continue
                yield e, r

    def export_run_dirs(self):
        """The config's local runs that exist now (export never trains: a partial grid
        exports what it has)."""
        return sorted({r["run_dir"] for _, r in self._export_records()
                       if Path(r["run_dir"], "run.json").is_file()})

    def export_inputs(self):
        return [f"{d}/run.json" for d in self.export_run_dirs()]

    def tidy_outputs(self):
        return [f for e in self.experiments for f in self.tidy_files(e)]

    def train_jobs(self):
        return sum(1 for key, groups in self.groups.items() for g in groups
                   if not self.imported(*key, g))


PLAN = Plan(config)
RESULTS = PLAN.root
K = PLAN.k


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


def _cell(wildcards):
    key = (wildcards.task, wildcards.variant, wildcards.budget)
    if key not in PLAN.cells:
        raise WorkflowError(f"no run {'/'.join(key)} in the config")
    return PLAN.cells[key]


def _group_seeds(wildcards):
    return [int(wildcards[s]) for s in SLOTS]


def train_seeds(wildcards):
    return " ".join(map(str, _group_seeds(wildcards)))


def train_algo(wildcards):
    return _cell(wildcards)["algo"]


def train_steps(wildcards):
    return _cell(wildcards)["steps"]


def _fmt_value(value):
    return str(value).lower() if isinstance(value, bool) else str(value)


def train_overrides(wildcards):
    """--set arguments (empty: no --set)."""
    items = [f"{k}={_fmt_value(v)}" for k, v in sorted(_cell(wildcards)["overrides"].items())]
    return f"--set {' '.join(shlex.quote(i) for i in items)}" if items else ""


def train_out(wildcards):
    group = tuple(_group_seeds(wildcards))
    return PLAN.group_dir(wildcards.task, wildcards.variant, wildcards.budget, group)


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


def tidy_inputs(wildcards):
    return PLAN.run_files(wildcards.experiment)


def tidy_records(wildcards):
    return PLAN.records(wildcards.experiment)


def _experiment_curves(wildcards):
    names = PLAN.cfg["experiments"][wildcards.experiment].get("curves") or []
    return [PLAN.curves[n] for n in names]


def tidy_curves(wildcards):
    """The outside curve sets the experiment shows: their descriptor files."""
    return [c.descriptor for c in _experiment_curves(wildcards)]


def tidy_curve_files(wildcards):
    return sorted({f for c in _experiment_curves(wildcards) for f in (c.descriptor, c.csv)})


def experiment_value(key):
    def get(wildcards):
        return PLAN.experiments[wildcards.experiment][key]
    return get


def experiment_labels(wildcards):
    return PLAN.labels([wildcards.experiment])


def runtime_inputs(wildcards):
    benchmarks = PLAN.benchmark_files(wildcards.experiment).values()
    files = {(split_bundle_path(p) or (p,))[0] for paths in benchmarks for p in paths}
    return {"runs": PLAN.run_files(wildcards.experiment, ("run.json",)),
            "benchmarks": sorted(files),
            "tidy": f"{RESULTS}/tidy/{wildcards.experiment}.csv"}  # for the provenance sidecar


def runtime_paper(wildcards):
    ref = PLAN.experiments[wildcards.experiment]["runtime_paper"]
    return repo_path(ref) if ref else None


def paper_results(wildcards):
    return repo_path(PLAN.experiments[wildcards.experiment]["paper_results"])


def pooled_tidy(kind):
    return [f"{RESULTS}/tidy/{e}.csv" for e in PLAN.pool(kind)]


def experiment_benchmarks(wildcards):
    return PLAN.benchmark_files(wildcards.experiment)


REFERENCE_SCORES = repo_path(PLAN.analysis["reference_scores"])
PYTHONPATH = ":".join([str(REPO)] + PLAN.plugin_paths)
CLAIMS_FILE = repo_path(PLAN.analysis["claims"])


def _check_claims(path):
    """A malformed claims file stops the workflow in one line, before any job runs."""
    import envs
    from analysis.claims import ClaimsError, load_claims

    try:
        load_claims(path, envs.SUITES)
    except ClaimsError as err:
        config_error(str(err))


_check_claims(CLAIMS_FILE)
FIGURE_PARAMS = dict(
    variants=experiment_value("analysis_variants"),
    tasks=experiment_value("tasks"),
    labels=experiment_labels,
    title=experiment_value("description"),
    smooth_window=PLAN.analysis["smooth_window"],
    styles=PLAN.analysis["styles"],
)
