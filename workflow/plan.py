"""The workflow's plan: the config validated and expanded into runs (one per variant x task x
budget x seed group) and outputs, the recorded runs audited, bundles imported (docs/workflow.md).

Plain Python, importable without a running Snakemake (tests/test_plan.py builds plans in-process);
workflow/rules/common.smk builds the one plan of a workflow and turns a PlanError into
Snakemake's one-line stop."""
import json
import shlex
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

import envs  # noqa: E402
from algorithms import registry, tracking  # noqa: E402
from algorithms.run_identity import BUDGET_KEYS  # noqa: E402  one run identity
from algorithms.run_identity import budget_tag as run_identity_budget_tag  # noqa: E402
from algorithms.stages import recorded_state, stage_error  # noqa: E402
from analysis.io import split_bundle_path  # noqa: E402
from analysis.names import QCVAE_ALGOS  # noqa: E402


class PlanError(Exception):
    """A config the plan refuses: one line naming the problem and what is valid."""


# ------------------------------------------------------------------------ the output kinds
# Tables and figures an experiment can feed. Pooled figures pool every experiment that lists
# them (one panel per suite: Gym, PyBullet, DMControl in the paper).
TABLE_KINDS = {
    "results": "mean ± std over seeds at results_steps (Table tab:mojoco_res)",
    "results_vs_paper": "our results beside the paper's (needs paper_results)",
    "runtime": "wall-clock, throughput and memory per variant (Table tab:consumer_time)",
    "mechanism": "EBP's Q-CVAE vs the actor, latent use, returns and cost (studies/ebp_mechanism/README.md)",
    "mechanism_vs_default": "each EBP reading minus the reference one (ebp), unpaired (every seed)",
    "gains": "the paper's average gain recomputed three ways, the baseline vs the paper's (needs "
             "paper_results; analysis/gains.py)",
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
TABLE_EXT_OF = {"results_vs_paper": ["md", "csv"], "mechanism_vs_default": ["md", "csv"],
                "gains": ["md", "csv"]}
FIGURE_EXT = ["pdf", "png", "csv"]
SETTINGS_EXT = ["md", "csv"]  # the settings that ran (rule table_settings), config-wide
TOY = "ToyEnv"


def config_error(message):
    """Refuse the config in one line (common.smk stops Snakemake with it, no traceback)."""
    raise PlanError(message)


def _known(items):
    return ", ".join(map(str, items))


# ------------------------------------------------------------------------------- validation
def _schema_message(error):
    where = ".".join(str(p) for p in error.absolute_path) or "(top level)"
    return f"{where}: {error.message}"


def validate_schema(cfg):
    """snakemake.utils.validate (fills the schema's defaults); its multi-line report is
    replaced by the best-matching error in one line."""
    from snakemake.exceptions import WorkflowError
    from snakemake.utils import validate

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


def _results_root(cfg):
    """The config's `results:` folder as given (relative to the working directory), refused
    when it is the file system's root or the checkout itself: outputs there would mix with the
    system's or the repository's own folders (tables/, the paper's tables)."""
    given = str(cfg.get("results", "results"))
    folder = Path(given or ".").resolve()
    if folder == Path(folder.anchor):
        config_error(f"results: '{given}' is the file system's root; give a folder of its own "
                     "(e.g. results)")
    if folder == REPO:
        config_error(f"results: '{given}' is the checkout itself ({REPO}); give a folder of "
                     "its own (e.g. results)")
    root = given.rstrip("/")
    return root or "."


def repo_path(path):
    """Config paths of inputs (the paper's tables) are relative to the repository."""
    p = Path(path)
    return str(p if p.is_absolute() else REPO / p)


class Plan:
    """The config expanded: runs (one per variant x task x budget x seed group) and outputs.
    audit_records: read the planned runs' run.json (the recorded-runs audit, stage markers);
    Snakemake's main process only, not every job's own parse (SLURM: thousands)."""

    def __init__(self, cfg, audit_records=True):
        validate_schema(cfg)
        self.cfg = cfg
        self.root = _results_root(cfg)
        self.plugin_paths = self._plugin_paths(cfg.get("plugins") or [])
        self.train = {"threads": 1, "seeds_per_job": 1, "device": "auto", "mem_mb": 4000,
                      "runtime": 1440, "gpu": 0, "gres": "", "set": {}, "track": [],
                      **cfg.get("train", {})}
        try:  # a tracker's package missing: one line before any job (algorithms/tracking.py)
            tracking.check(self.train["track"])
        except tracking.TrackingError as error:
            config_error(f"train.track: {error}")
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
        self._recorded = self._check_recorded_runs() if audit_records else None
        self._check_pools()
        self._load_imports()
        self._load_curves()
        self.claims_file = repo_path(self.analysis["claims"])
        self._check_claims()
        self.export_spec()  # export.experiments checked here, before any rule is parsed
        if self._recorded is not None:  # the config accepted: only now a file is written
            self._mark_stages(self._recorded)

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
        for name, spec in (self.cfg.get("variants") or {}).items():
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
        # a built-in's name or 'package.module:Class' in an experiment needs no definition:
        # that algorithm with its defaults (and train.set)
        for spec in self.cfg["experiments"].values():
            for name in spec["variants"]:
                if name not in self.variants and (name in registry.ALGORITHMS or ":" in name):
                    try:
                        registry.agent_class(name)
                    except registry.ConfigError as err:
                        config_error(f"variant '{name}': {err}")
                    self.variants[name] = {"algo": name, "set": {}, "label": None}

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
                                 f"{_known(self.variants) or 'none'}. A built-in algorithm "
                                 f"({_known(registry.ALGORITHMS)}) or 'package.module:Class' "
                                 "needs no definition; define any other name under `variants:`, "
                                 f"e.g. `{v}: {{algo: td3, set: {{policy_freq: 1}}}}` "
                                 "(docs/config.md)")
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
            for kind in ("results_vs_paper", "gains"):
                if kind in tables and not spec.get("paper_results"):
                    config_error(f"{where}: table '{kind}' needs paper_results "
                                 "(e.g. tables/paper/gym_results.csv)")
            gains = {"target": "ebp", "baseline": "td3", **(spec.get("gains") or {})}
            if "gains" in tables:
                # the target may run in another experiment (or not yet): its rows then read
                # "not run"; the baseline is this experiment's
                if gains["baseline"] not in spec["variants"]:
                    config_error(f"{where}: gains baseline '{gains['baseline']}' is not one of "
                                 f"its variants")
                if gains["target"] not in self.variants and gains["target"] not in spec["variants"]:
                    config_error(f"{where}: gains target '{gains['target']}' is not a defined "
                                 f"variant")
                for key in ("versions", "outside"):
                    if gains.get(key) and not Path(repo_path(gains[key])).is_file():
                        config_error(f"{where}: gains {key} file '{gains[key]}' does not exist")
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
                "until": spec.get("until"), "gains": gains,
                "runtime_paper": spec.get("runtime_paper"), "q_variant": q_variant}
        targets = self.analysis["target"]
        targets = [targets] if isinstance(targets, str) else list(targets)
        if any("probability_of_improvement" in e["figures"] for e in self.experiments.values()):
            for target in targets:
                if target not in self.variants:
                    config_error(f"analysis.target '{target}' is not a defined variant")

    # -- runs
    budget_tag = staticmethod(run_identity_budget_tag)  # algorithms/run_identity.py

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
                stage = self._stage(ename, e, algo, overrides)
                for task in e["tasks"]:
                    cell = self.cells.setdefault((task, canon, tag), {
                        "algo": algo, "overrides": overrides, "steps": e["budget"]["steps"],
                        "seeds": set(), "stage": 0})
                    cell["seeds"].update(e["seeds"])
                    # a run shared by experiments goes as far as the furthest asks
                    cell["stage"] = max(cell["stage"], stage)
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

    def _stage(self, ename, e, algo, overrides):
        """Where the experiment's runs of this variant stop: its `until` (checked as the CLI
        checks it), else the budget."""
        steps, until = e["budget"]["steps"], e.get("until")
        if until is None:
            return steps
        table = self.algo_tables.get(algo) or registry.LOOP_HYPERPARAMS
        hp = {"diag_every": table.get("diag_every", registry.LOOP_HYPERPARAMS["diag_every"])[0],
              **overrides, "steps": steps, "eval_every": e["budget"]["eval_every"]}
        problem = stage_error(until, hp)
        if problem:
            config_error(f"experiment '{ename}': {problem.replace('--until', 'until:')}")
        return until

    def stage_marker(self, task, variant, tag, group):
        """A train job's input, when it exists, whose date says whether a paused run must go
        on (see _mark_stages): written now when the plan asks for more than a seed's stage,
        which makes Snakemake rerun the job (it resumes from the kept checkpoint); afterwards
        older than the job's outputs, so it triggers nothing."""
        return f"{self.root}/runs/{task}/{variant}/{tag}/.stage-{self.group_name(group)}"

    def _mark_stages(self, records):
        """records: {seed_dir: run.json dict}. Write the marker of every group with a seed
        paused short of its cell's stage (called once every check has passed: a config that
        stops the plan writes nothing, and a plan of finished runs writes nothing either). A
        group taken from bundles has no train job, so no marker."""
        from algorithms.io import write_text_atomic

        for key, cell in self.cells.items():
            for group in self.groups[key]:
                if self.imported(*key, group):
                    continue
                for s in group:
                    record = records.get(self.seed_dirs[key + (s,)]) or {}
                    done = record.get("steps_done")
                    if record.get("status") == "paused" and isinstance(done, int) \
                            and done < cell["stage"]:
                        write_text_atomic(self.stage_marker(*key, group),
                                          f"stage {cell['stage']} (paused at {done})\n")
                        break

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
          resume, so the plan warns.
        Returns {seed_dir: run.json dict}, for the stage markers (_mark_stages)."""
        from algorithms import run_identity

        stopped, contradicting, records = [], [], {}
        for (task, canon, tag, _seed), seed_dir in self.seed_dirs.items():
            try:
                record = json.loads(Path(seed_dir, "run.json").read_text())
            except (OSError, ValueError):
                continue
            if not isinstance(record, dict):
                continue
            records[seed_dir] = record
            if recorded_state(record) == "stopped":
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
            diff = run_identity.describe(run_identity.first_difference(
                cell["algo"], known, cell["overrides"], ignore=("steps",)))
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
        return records

    def train_arguments(self, task, variant, tag, group):
        """The arguments of the train job of one seed group (workflow/rules/train.smk fills them
        into its command line, beside --task, --threads, --device and --diverged-ok), "" where
        one is left out, each quoted for a shell but `out`, which the rule quotes: algo, seeds,
        steps (an int, as Snakemake has recorded it), until (--until STAGE when the run pauses
        short of its budget), overrides (--set with what differs from the defaults), track
        (--track with the live views) and out (the group's folder)."""
        cell = self.cells[(task, variant, tag)]
        overrides = [f"{k}={str(v).lower() if isinstance(v, bool) else v}"  # as the CLI reads
                     for k, v in sorted(cell["overrides"].items())]
        track = self.train["track"]
        return {"algo": shlex.quote(cell["algo"]), "seeds": " ".join(map(str, group)),
                "steps": cell["steps"],
                "until": f"--until {cell['stage']}" if cell["stage"] < cell["steps"] else "",
                "overrides": f"--set {' '.join(map(shlex.quote, overrides))}" if overrides else "",
                "track": f"--track {' '.join(map(shlex.quote, track))}" if track else "",
                "out": self.group_dir(task, variant, tag, group)}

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

    def settings_variants(self):
        """The settings table's variants (analysis/settings_table.py), in the config's order:
        each variant the experiments use, its algorithm, label and runs, every run with its
        run.json and the settings the config resolves it to (the variant's set + train.set + the
        experiment's budget), shown while the run is not made yet."""
        out, resolved = {}, {}
        for ename, e in self.experiments.items():
            tag = self.budget_tag(e["budget"])
            for r in self.records(ename):
                v = r["variant"]
                spec = out.setdefault(v, {"algo": self.variants[v]["algo"],
                                          "label": self.label(v), "runs": []})
                key = (r["task"], self.canonical[v], tag)
                if key not in resolved:
                    cell = self.cells[key]
                    hp = {**cell["overrides"], "steps": cell["steps"]}
                    installed = self.algo_tables.get(cell["algo"]) is not None
                    resolved[key] = registry.resolve(cell["algo"], hp) if installed else hp
                spec["runs"].append({"run_json": f"{r['run_dir']}/run.json",
                                     "planned": resolved[key], "experiment": ename,
                                     "task": r["task"], "seed": r["seed"]})
        return out

    # -- runs from bundles (analysis/bundle.py, docs/results.md)
    def _load_imports(self):
        """Open and check every bundle of `imports`, then decide for each planned run whether
        a source (the local folder or a bundle) already holds it: those never train."""
        from analysis.bundle import BundleError, Limits, PlannedRun, check_variants
        from analysis.bundle import choose_sources, open_bundle

        self.sources, self.bundles = {}, []
        entries = [e if isinstance(e, dict) else {"path": e, "id": None}
                   for e in self.cfg.get("imports") or []]
        paths = [e["path"] for e in entries]
        for path in paths:
            if paths.count(path) > 1:
                config_error(f"imports: '{path}' is listed twice")
        prefer = list(self.cfg.get("import_prefer") or [])
        for name in prefer:
            if name != "local" and name not in paths:
                config_error(f"import_prefer: '{name}' is neither 'local' nor one of imports "
                             f"({_known(paths) or 'none'})")
        if not paths:
            return
        try:
            limits = Limits(**(self.cfg.get("import_limits") or {})).check("import_limits")
            self.bundles = [open_bundle(e["path"], limits, e["id"]) for e in entries]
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

    # -- the analysis rules' inputs, per experiment (workflow/rules/analysis.smk)
    def curve_sets(self, experiment):
        names = self.cfg["experiments"][experiment].get("curves") or []
        return [self.curves[n] for n in names]

    def curve_descriptors(self, experiment):
        """The outside curve sets the experiment shows: their descriptor files."""
        return [c.descriptor for c in self.curve_sets(experiment)]

    def curve_files(self, experiment):
        return sorted({f for c in self.curve_sets(experiment) for f in (c.descriptor, c.csv)})

    def runtime_inputs(self, experiment):
        """The runtime table's inputs: the runs' run.json, the processes' benchmark TSVs (or the
        bundles holding them), and the tidy table (for the provenance sidecar)."""
        benchmarks = self.benchmark_files(experiment).values()
        files = {(split_bundle_path(p) or (p,))[0] for paths in benchmarks for p in paths}
        return {"runs": self.run_files(experiment, ("run.json",)), "benchmarks": sorted(files),
                "tidy": self.tidy_table(experiment)}

    def runtime_paper(self, experiment):
        ref = self.experiments[experiment]["runtime_paper"]
        return repo_path(ref) if ref else None

    def paper_results(self, experiment):
        return repo_path(self.experiments[experiment]["paper_results"])

    def gains_inputs(self, experiment):
        """The gains table's inputs: the tidy table, the paper's results, the optional CSVs."""
        e = self.experiments[experiment]
        files = {"tidy": self.tidy_table(experiment),
                 "paper": repo_path(e["paper_results"])}
        for key in ("versions", "outside"):
            if e["gains"].get(key):
                files[key] = repo_path(e["gains"][key])
        return files

    def settings_inputs(self):
        """Every planned run's run.json (or the bundle holding it): the settings table follows
        the runs, and is remade when one of them changes."""
        return sorted({f for e in self.experiments for f in self.run_files(e, ("run.json",))})

    # -- outputs
    def tidy_table(self, experiment):
        """The experiment's tidy table (analysis.tidy), the first of its tidy_files."""
        return f"{self.root}/tidy/{experiment}.csv"

    def tidy_files(self, experiment):
        base = f"{self.root}/tidy/{experiment}"
        return [f"{base}.csv", f"{base}_diagnostics.csv", f"{base}_value_profiles.csv",
                f"{base}_problems.txt"]

    def table_files(self):
        base = f"{self.root}/tables"
        out = [f"{base}/hyperparameters.{x}" for x in TABLE_EXT]
        out += [f"{base}/settings.{x}" for x in SETTINGS_EXT]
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
                                  "tables": [f"{tables}/claims", f"{tables}/hyperparameters",
                                             f"{tables}/settings"]}
        return out

    def _check_claims(self):
        """A malformed claims file stops the workflow in one line, before any job runs."""
        from analysis.claims_file import ClaimsError, load_claims

        try:
            load_claims(self.claims_file, envs.SUITES)
        except ClaimsError as err:
            config_error(str(err))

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
