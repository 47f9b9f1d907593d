"""The workflow's plan in-process (workflow/plan.py, docs/workflow.md): every bad config is
refused with one line before any job (tests/test_workflow.py checks once, end to end, that the
line reaches the user through Snakemake), and a small config expands into its runs."""
import atexit
import json
import shutil
import tempfile
from pathlib import Path

import pytest

from workflow.plan import Plan, PlanError

ROOT = Path(__file__).resolve().parents[1]


# ----------------------------------------------------------------------------- bad configs
def minimal_config():
    return {
        "variants": {"td3": {"algo": "td3"}, "ebp": {"algo": "ebp"}},
        "experiments": {
            "e": {"variants": ["td3", "ebp"], "tasks": ["HalfCheetah-v5"], "seeds": [0, 1],
                  "budget": {"steps": 100, "eval_every": 50},
                  "figures": ["learning_curves"]},
        },
    }


def _bad(edit):
    cfg = minimal_config()
    edit(cfg)
    return cfg


def _set(path, value):
    def edit(cfg):
        node = cfg
        for key in path[:-1]:
            node = node[key]
        node[path[-1]] = value
    return edit


BAD_CONFIGS = {
    "unknown algorithm": (
        _set(["variants", "td3", "algo"], "td4"),
        "variant 'td3': unknown algorithm 'td4'; known algorithms: ddpg, td3,"),
    "unknown task": (
        _set(["experiments", "e", "tasks"], ["Foo-v1"]),
        "experiment 'e': unknown task 'Foo-v1'; known tasks: HalfCheetah-v5,"),
    "unknown variant key": (
        _set(["variants", "td3", "set"], {"alhpa": 0.1}),
        "variant 'td3': unknown hyperparameter 'alhpa' for td3; valid:"),
    "unknown variant": (
        _set(["experiments", "e", "variants"], ["td3", "sac2"]),
        "experiment 'e': unknown variant 'sac2'; defined variants: td3, ebp"),
    "unknown figure": (
        _set(["experiments", "e", "figures"], ["learning_curvs"]),
        "experiment 'e': unknown figure 'learning_curvs'; known figures:"),
    "a stage that is no multiple of eval_every": (
        _set(["experiments", "e", "until"], 70),
        "experiment 'e': bad stage until: 70: a pause must be a multiple of eval_every (50)"),
    "unknown table": (
        _set(["experiments", "e", "tables"], ["result"]),
        "experiment 'e': unknown table 'result'; known tables: results,"),
    "a mechanism table without an EBP variant": (
        lambda cfg: cfg["experiments"]["e"].update(variants=["td3"],
                                                   tables=["mechanism_vs_default"]),
        "experiment 'e': table 'mechanism_vs_default' needs an ebp or ebp_ddpg "
        "variant"),
    "wrong type (schema)": (
        _set(["experiments", "e", "seeds"], "0,1"),
        "experiments.e.seeds: '0,1' is not of type 'array'"),
    "wrong type (hyperparameter value)": (
        _set(["variants", "ebp", "set"], {"alpha": "high"}),
        "variant 'ebp': bad value 'high' for 'alpha': expected float"),
    "empty seed list": (
        _set(["experiments", "e", "seeds"], []),
        "experiments.e.seeds: [] should be non-empty"),
    "out-of-range hyperparameter": (
        _set(["variants", "ebp", "set"], {"H": 0}),
        "variant 'ebp': bad value 0 for 'H': must be >= 1"),
    "malformed claims file": (
        lambda cfg: cfg.update(analysis={"claims": str(BAD_CLAIMS)}),
        "claims file: claim 'x': unknown statistic 'median'"),
    "seed groups that do not divide": (
        lambda cfg: cfg.update(train={"seeds_per_job": 3}),
        "train.seeds_per_job = 3 does not divide the 2 seeds of variant"),
    "an infinite integer (YAML .inf)": (
        _set(["variants", "td3", "set"], {"hidden": float("inf")}),
        "variant 'td3': bad value 'inf' for 'hidden': expected int"),
    "an infinite learning rate": (
        _set(["train"], {"set": {"actor_lr": float("inf")}}),
        "variant 'td3' (with train.set): bad value inf for 'actor_lr': must be "
        "> 0, finite"),
    "results at the root": (
        lambda cfg: cfg.update(results="/"),
        "results: '/' is the file system's root"),
    "results the checkout itself": (
        lambda cfg: cfg.update(results=str(ROOT)),
        f"results: '{ROOT}' is the checkout itself"),
}


# one folder per test process: pytest-xdist's workers (make test) must not write each other's files
SCRATCH = Path(tempfile.mkdtemp(prefix="ebp-suite-plan-")).resolve()
atexit.register(shutil.rmtree, SCRATCH, ignore_errors=True)
BAD_CLAIMS = SCRATCH / "bad-claims.yaml"
# bundles from elsewhere (docs/results.md), written by hand_bundles() before the bad configs run
BUNDLES = SCRATCH / "bundles"
HAND_RUN = "runs/ToyEnv/other/steps100-eval50/seed0"


def hand_bundles():
    """A good bundle of one hand-written run (variant 'other', in no config here), and two
    forged from it: its run.json's seed 'abc' (checksums recomputed), and a member of 8 MB of
    zeros (deflate about 1000:1, beyond the ratio cap)."""
    from analysis import bundle as B
    from tests.test_bundle import forge, patch_headers

    BUNDLES.mkdir(exist_ok=True)
    run = BUNDLES / "results" / HAND_RUN
    run.mkdir(parents=True, exist_ok=True)
    (run / "eval.csv").write_text("step,return_mean\n0,1\n50,2\n100,3\n")
    (run / "diagnostics.csv").write_text("step,critic_loss\n50,0.1\n100,0.2\n")
    (run / "run.json").write_text(json.dumps({
        "algo": "td3", "task": "ToyEnv", "seed": 0, "status": "finished", "steps_done": 100,
        "hyperparams": {"steps": 100, "eval_every": 50}, "git_commit": "hand-written"}))
    good = BUNDLES / "good.zip"
    B.export_bundle(BUNDLES / "results", good)
    forge(good, BUNDLES / "seed_abc.zip", edit=lambda n, d: json.dumps(
        {**json.loads(d), "seed": "abc"}).encode() if n.endswith("run.json") else d)
    forge(good, BUNDLES / "zeros.zip", extra=[("tidy/zeros.csv", bytes(8 * 2**20))])
    forge(good, BUNDLES / "runs1.zip", manifest_edit=lambda m: {**m, "runs": [1]})
    patch_headers(shutil.copyfile(good, BUNDLES / "encrypted.zip"), f"{HAND_RUN}/eval.csv", 6,
                  8, 0x1)
    return B.open_bundle(good).id


BAD_CONFIGS.update({
    "a malformed bundle": (
        lambda cfg: cfg.update(imports=[str(BUNDLES / "seed_abc.zip")]),
        f"bundle {BUNDLES / 'seed_abc.zip'}: {HAND_RUN}/run.json: 'seed' is "
        "'abc', expected a whole number"),
    "a bundle whose manifest lists runs [1]": (
        lambda cfg: cfg.update(imports=[str(BUNDLES / "runs1.zip")]),
        f"bundle {BUNDLES / 'runs1.zip'}: manifest.json 'runs' entry 0 is 1, "
        "expected an object with a 'dir'"),
    "a bundle with an encrypted member": (
        lambda cfg: cfg.update(imports=[str(BUNDLES / "encrypted.zip")]),
        f"bundle {BUNDLES / 'encrypted.zip'}: member {HAND_RUN}/eval.csv is "
        "encrypted"),
    "a bundle beyond the caps": (
        lambda cfg: cfg.update(imports=[str(BUNDLES / "zeros.zip")]),
        f"bundle {BUNDLES / 'zeros.zip'}: member tidy/zeros.csv inflates"),
    "a lower cap": (
        lambda cfg: cfg.update(imports=[str(BUNDLES / "zeros.zip")],
                               import_limits={"member_mb": 4, "ratio": 10_000}),
        f"bundle {BUNDLES / 'zeros.zip'}: member tidy/zeros.csv is 8388608 "
        "bytes uncompressed, above the cap of 4 MB per member"),
    "an infinite cap": (
        lambda cfg: cfg.update(imports=[str(BUNDLES / "good.zip")],
                               import_limits={"ratio": float("inf")}),
        "import_limits: ratio must be a finite number > 0, not inf"),
    "a pinned id that differs": (
        lambda cfg: cfg.update(imports=[{"path": str(BUNDLES / "good.zip"), "id": "0" * 64}]),
        f"bundle {BUNDLES / 'good.zip'}: its id is "),
    "a pin that is not a full id": (
        lambda cfg: cfg.update(imports=[{"path": str(BUNDLES / "good.zip"), "id": "abc"}]),
        "imports.0.id: 'abc' does not match"),
})


@pytest.fixture(scope="module")
def bad_inputs():
    BAD_CLAIMS.write_text("schema: 1\nclaims:\n- {id: x, words: w, where: w, statistic: median, "
                          "tasks: [A], step: 1, rule: {side: above, threshold: 0}}\n")
    hand_bundles()


def plan_of(cfg, tmp_path, **kwargs):
    """The plan of `cfg` with its results in tmp_path (unless cfg names its own)."""
    cfg.setdefault("results", str(tmp_path / "results"))
    return Plan(cfg, **kwargs)


@pytest.mark.parametrize("name", BAD_CONFIGS)
def test_a_bad_config_is_refused_in_one_line(name, bad_inputs, tmp_path):
    edit, expected = BAD_CONFIGS[name]
    with pytest.raises(PlanError) as err:
        plan_of(_bad(edit), tmp_path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(expected), message
    assert not (tmp_path / "results").exists()  # refused before anything is written


# ----------------------------------------------------------------------------- expansion
def test_a_small_config_expands_into_cells_seed_groups_and_seed_folders(tmp_path):
    """2 variants (one defined twice under two names) x 1 task x 4 seeds, 2 seeds per job:
    2 cells, each 2 groups of 2 seeds, 4 train jobs; the duplicate trains nothing of its own."""
    cfg = minimal_config()
    cfg["variants"]["td3_again"] = {"algo": "td3"}
    cfg["experiments"]["e"].update(variants=["td3", "ebp", "td3_again"], seeds=[3, 0, 2, 1])
    cfg["train"] = {"seeds_per_job": 2}
    plan = plan_of(cfg, tmp_path)
    tag = "steps100-eval50"
    assert sorted(plan.cells) == [("HalfCheetah-v5", "ebp", tag), ("HalfCheetah-v5", "td3", tag)]
    assert plan.canonical == {"td3": "td3", "ebp": "ebp", "td3_again": "td3"}
    assert plan.cells[("HalfCheetah-v5", "td3", tag)]["seeds"] == {0, 1, 2, 3}
    assert plan.cells[("HalfCheetah-v5", "td3", tag)]["stage"] == 100
    assert plan.groups[("HalfCheetah-v5", "td3", tag)] == [(0, 1), (2, 3)]
    base = f"{tmp_path}/results/runs/HalfCheetah-v5/td3/{tag}"
    assert plan.seed_dirs[("HalfCheetah-v5", "td3", tag, 2)] == f"{base}/seeds2-3/seed2"
    assert plan.train_jobs() == 4
    # the duplicate's records point at the shared runs, under its own name
    records = [r for r in plan.records("e") if r["variant"] == "td3_again"]
    assert [r["seed"] for r in records] == [3, 0, 2, 1]
    assert records[1]["run_dir"] == f"{base}/seeds0-1/seed0"


def test_the_settings_table_gets_each_variant_with_its_runs_and_their_resolved_settings(tmp_path):
    """The settings table's input (Plan.settings_variants): variants in the config's order, a
    duplicate under its own name with the shared run's settings, train.set and the variant's set
    resolved over the defaults."""
    cfg = minimal_config()
    cfg["variants"]["td3_d1"] = {"algo": "td3", "set": {"policy_freq": 1}, "label": "TD3 (d=1)"}
    cfg["variants"]["td3_again"] = {"algo": "td3"}
    cfg["experiments"]["e"]["variants"] = ["ebp", "td3", "td3_d1", "td3_again"]
    cfg["train"] = {"set": {"hidden": 16}}
    plan = plan_of(cfg, tmp_path)
    out = plan.settings_variants()
    assert list(out) == ["ebp", "td3", "td3_d1", "td3_again"]
    assert {v: (out[v]["algo"], out[v]["label"]) for v in out} == {
        "ebp": ("ebp", "EBP"), "td3": ("td3", "TD3"), "td3_d1": ("td3", "TD3 (d=1)"),
        "td3_again": ("td3", "td3_again")}
    runs = out["td3_d1"]["runs"]
    assert [(r["experiment"], r["task"], r["seed"]) for r in runs] == [
        ("e", "HalfCheetah-v5", 0), ("e", "HalfCheetah-v5", 1)]
    assert runs[1]["run_json"] == (f"{tmp_path}/results/runs/HalfCheetah-v5/td3_d1/"
                                   "steps100-eval50/seed1/run.json")
    planned = runs[0]["planned"]
    assert (planned["policy_freq"], planned["hidden"], planned["steps"]) == (1, 16, 100)
    assert planned["tau"] == 0.005  # a default the config does not name (Table 4)
    assert out["td3"]["runs"][0]["planned"]["policy_freq"] == 2
    assert out["td3_again"]["runs"][0]["planned"] == out["td3"]["runs"][0]["planned"]
    assert out["td3_again"]["runs"][0]["run_json"] == out["td3"]["runs"][0]["run_json"]


def test_a_train_job_gets_its_command_line_from_the_plan(tmp_path):
    """Plan.train_arguments: what differs from the defaults as --set (a boolean as the CLI reads
    it, sorted), --until only for a pause short of the budget, --track, the group's folder."""
    cfg = minimal_config()
    cfg["variants"]["ebp_nopgc"] = {"algo": "ebp", "set": {"pgc": False, "alpha": 0.05}}
    cfg["experiments"]["e"].update(variants=["td3", "ebp_nopgc"], seeds=[0, 1], until=50)
    cfg["train"] = {"seeds_per_job": 2, "track": ["tensorboard"],
                    "set": {"hidden": 16, "diag_every": 50}}
    plan = plan_of(cfg, tmp_path / "with space")
    folder = f"{tmp_path}/with space/results/runs/HalfCheetah-v5/ebp_nopgc/steps100-eval50/seeds0-1"
    assert plan.train_arguments("HalfCheetah-v5", "ebp_nopgc", "steps100-eval50", (0, 1)) == {
        "algo": "ebp", "seeds": "0 1", "steps": 100, "until": "--until 50",
        "overrides": "--set alpha=0.05 diag_every=50 eval_every=50 hidden=16 pgc=false",
        "track": "--track tensorboard", "out": folder}  # the rule quotes out itself
    cfg["experiments"]["e"].pop("until")
    cfg.pop("results")
    cfg["train"] = {}
    plan = plan_of(cfg, tmp_path)
    assert plan.train_arguments("HalfCheetah-v5", "td3", "steps100-eval50", (1,)) == {
        "algo": "td3", "seeds": "1", "steps": 100, "until": "", "overrides": "--set eval_every=50",
        "track": "", "out": f"{tmp_path}/results/runs/HalfCheetah-v5/td3/steps100-eval50"}


def test_the_analysis_rules_inputs_of_an_experiment(tmp_path):
    """The gains and runtime tables' inputs from the plan: repository files as absolute paths,
    the optional ones only where the experiment names them."""
    repo = ROOT
    cfg = minimal_config()
    cfg["experiments"]["e"].update(paper_results="tables/paper/gym_results.csv",
                                   runtime_paper="tables/paper/runtime.csv", tables=["gains"],
                                   gains={"target": "ebp", "baseline": "td3",
                                          "outside": "studies/first_column/outside_td3.csv"})
    plan = plan_of(cfg, tmp_path)
    tidy = f"{tmp_path}/results/tidy/e.csv"
    assert plan.gains_inputs("e") == {
        "tidy": tidy, "paper": str(repo / "tables/paper/gym_results.csv"),
        "outside": str(repo / "studies/first_column/outside_td3.csv")}
    assert plan.paper_results("e") == str(repo / "tables/paper/gym_results.csv")
    assert plan.runtime_paper("e") == str(repo / "tables/paper/runtime.csv")
    runtime = plan.runtime_inputs("e")
    assert runtime["tidy"] == tidy and len(runtime["runs"]) == 4  # 2 variants x 2 seeds
    assert all(f.endswith("/run.json") for f in runtime["runs"])
    assert runtime["benchmarks"] == sorted(
        f"{tmp_path}/results/benchmarks/train/HalfCheetah-v5/{v}/steps100-eval50/seed{s}.tsv"
        for v in ("td3", "ebp") for s in (0, 1))
    assert plan.settings_inputs() == sorted(runtime["runs"])
    assert plan.curve_descriptors("e") == [] and plan.curve_files("e") == []


def test_one_seed_per_job_names_the_seed_folder_directly(tmp_path):
    plan = plan_of(minimal_config(), tmp_path)
    key = ("HalfCheetah-v5", "ebp", "steps100-eval50")
    assert plan.groups[key] == [(0,), (1,)]
    assert plan.seed_dirs[key + (1,)] == f"{tmp_path}/results/runs/{'/'.join(key)}/seed1"
    assert plan.group_name((1,)) == "seed1" and plan.group_name((0, 1)) == "seeds0-1"


def test_the_budget_tag_names_every_budget_key_the_budget_sets():
    assert Plan.budget_tag({"steps": 100, "eval_every": 50}) == "steps100-eval50"
    assert Plan.budget_tag({"steps": 100, "eval_every": 50, "start_steps": 20,
                            "eval_episodes": 2}) == "steps100-eval50-start20-ep2"


def test_a_built_in_variant_needs_no_definition(tmp_path):
    cfg = minimal_config()
    del cfg["variants"]
    cfg["experiments"]["e"]["variants"] = ["sac"]
    plan = plan_of(cfg, tmp_path)
    assert plan.variants == {"sac": {"algo": "sac", "set": {}, "label": None}}
    assert plan.cells[("HalfCheetah-v5", "sac", "steps100-eval50")]["algo"] == "sac"
    assert plan.label("sac") == "SAC"


def test_overrides_keep_only_what_differs_from_the_defaults(tmp_path):
    """A variant's set equal to the registry default passes nothing on the command line; the
    budget's eval_every and start_steps, which differ from the defaults, do."""
    from algorithms import registry

    cfg = minimal_config()
    default = registry.defaults("td3")["policy_freq"][0]
    cfg["variants"]["td3"]["set"] = {"policy_freq": default, "tau": 0.01}
    cfg["experiments"]["e"]["budget"]["start_steps"] = 20
    plan = plan_of(cfg, tmp_path)
    cell = plan.cells[("HalfCheetah-v5", "td3", "steps100-eval50-start20")]
    assert cell["overrides"] == {"tau": 0.01, "eval_every": 50, "start_steps": 20}


def test_the_schema_fills_its_defaults_into_the_config(tmp_path):
    cfg = minimal_config()
    plan = plan_of(cfg, tmp_path)
    assert cfg["imports"] == [] and cfg["analysis"]["claims"] == "tables/paper/claims.yaml"
    assert plan.claims_file == str(ROOT / "tables/paper/claims.yaml")


# ----------------------------------------------------------------- the recorded-runs audit
def test_the_audit_marks_stages_only_when_asked(tmp_path):
    """audit_records=True (Snakemake's main process) writes a group's stage marker only when a
    seed of it is paused short of the stage its cell asks; audit_records=False (a job's own
    parse) reads and writes nothing."""
    plan_of(minimal_config(), tmp_path, audit_records=False)
    assert not (tmp_path / "results").exists()
    plan = plan_of(minimal_config(), tmp_path)
    assert not (tmp_path / "results").exists()  # nothing paused: nothing written
    key = ("HalfCheetah-v5", "td3", "steps100-eval50")
    seed_dir = Path(plan.seed_dirs[key + (1,)])
    seed_dir.mkdir(parents=True)
    (seed_dir / "run.json").write_text(json.dumps(
        {"algo": "td3", "status": "paused", "steps_done": 50, "until": 50,
         "hyperparams": {"eval_every": 50}}))
    plan_of(minimal_config(), tmp_path, audit_records=False)
    marker = Path(plan.stage_marker(*key, (1,)))
    assert not marker.exists()
    plan_of(minimal_config(), tmp_path)
    assert marker.read_text() == "stage 100 (paused at 50)\n"
    assert not Path(plan.stage_marker(*key, (0,))).exists()


def test_a_finished_run_with_other_settings_stops_the_plan(tmp_path):
    plan = plan_of(minimal_config(), tmp_path)
    seed_dir = Path(plan.seed_dirs[("HalfCheetah-v5", "td3", "steps100-eval50", 0)])
    seed_dir.mkdir(parents=True)
    (seed_dir / "run.json").write_text(json.dumps(
        {"algo": "td3", "status": "finished", "hyperparams": {"eval_every": 50, "policy_freq": 7}}))
    with pytest.raises(PlanError, match=r"seed0/run.json ended with other settings than "
                                        r"variant 'td3' asks now: 'policy_freq' is 7 there"):
        plan_of(minimal_config(), tmp_path)
    assert (seed_dir / "run.json").is_file()  # nothing deleted
    plan_of(minimal_config(), tmp_path, audit_records=False)  # a job's parse does not read it


def test_the_audit_reads_a_run_as_it_ran(tmp_path):
    """The cases of a finished run's record against the config, in-process (tests/test_workflow.py
    runs the first through Snakemake): its own value stated is the same run, a default changed
    since the run needs the run's value in the config, a key the run predates is its default,
    and a train.set key, which is not in the run's path, is compared too."""
    plan = plan_of(minimal_config(), tmp_path)
    seed_dir = Path(plan.seed_dirs[("HalfCheetah-v5", "td3", "steps100-eval50", 0)])
    seed_dir.mkdir(parents=True)

    def record(**hyperparams):
        (seed_dir / "run.json").write_text(json.dumps(
            {"algo": "td3", "status": "finished", "hyperparams": {"eval_every": 50, **hyperparams}}))

    def plan_with(variant_set, train_set=None):
        cfg = minimal_config()
        cfg["variants"]["td3"]["set"] = variant_set
        if train_set:
            cfg["train"] = {"set": train_set}
        return plan_of(cfg, tmp_path)

    record(tau=0.005, policy_noise=0.2)
    with pytest.raises(PlanError, match=r"variant 'td3' asks now: 'tau' is 0.005 there, 0.01 "):
        plan_with({"tau": 0.01})
    plan_with({"tau": 0.005})  # its value stated: the same run, accepted
    record(tau=0.01, policy_noise=0.2)  # a default changed since the run
    with pytest.raises(PlanError, match=r"'tau' is 0.01 there, 0.005 here"):
        plan_with({})
    plan_with({"tau": 0.01})
    record(tau=0.005)  # a run from before policy_noise was recorded: its default then
    plan_with({})
    record(tau=0.005, eval_episodes=1)
    with pytest.raises(PlanError, match=r"'eval_episodes' is 1 there, 2 here"):
        plan_with({}, train_set={"eval_episodes": 2})


def test_a_run_taken_from_a_bundle_trains_nothing_and_writes_nothing(tmp_path):
    """The hand-written bundle's run (variant 'other', td3 on ToyEnv, seed 0) is the plan's:
    no train job, and no stage marker (the marker is a train job's input)."""
    hand_bundles()
    cfg = {"variants": {"other": {"algo": "td3"}}, "imports": [str(BUNDLES / "good.zip")],
           "experiments": {"e": {"variants": ["other"], "tasks": ["ToyEnv"], "seeds": [0],
                                 "budget": {"steps": 100, "eval_every": 50}}}}
    plan = plan_of(cfg, tmp_path)
    assert plan.train_jobs() == 0
    assert plan.imported("ToyEnv", "other", "steps100-eval50", (0,))
    assert plan.records("e")[0]["run_dir"].endswith(f"good.zip!/{HAND_RUN}")
    assert not (tmp_path / "results").exists()
