"""The Snakemake workflow: config validation end to end, the paper's DAG, lint (docs/workflow.md).

Every case runs the real `snakemake` on the repository's Snakefile with a temporary working
directory (--directory), so nothing under the repository's results/ is read or written. Bad
configs must stop snakemake with one line and before any job runs.
"""
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests import warm_fork
from tests.test_plan import BAD_CONFIGS, BUNDLES, _bad, hand_bundles, minimal_config

ROOT = Path(__file__).resolve().parents[1]
SNAKEMAKE = Path(sys.executable).parent / "snakemake"


def snakemake_env(base=None):
    """The environment of a snakemake process (base: os.environ), with a `scontrol` that fails
    at once and the venv's bin first on PATH.

    Importing snakemake imports its SLURM executor plugin, which runs `scontrol show config`
    (10 s timeout). Where SLURM's client tools are installed but no controller answers (this
    machine after `scripts/slurm_cluster.sh stop`), that costs 9 s per snakemake start; the
    stub makes the plugin see "no SLURM" immediately. Nothing run with it submits to SLURM;
    the end-to-end run through a real cluster (scripts/ci_slurm_smoke.sh) uses the real one."""
    base = os.environ if base is None else base
    return {**base, "PATH": os.pathsep.join([str(warm_fork.no_scontrol()),
                                             str(Path(sys.executable).parent),
                                             base.get("PATH", "")])}


ENV = snakemake_env()
# Snakemake's own notice, printed at every start that reads the repository's workflow profile
PROFILE_NOTICE = ("Using workflow specific profile profiles/default for setting default command "
                  "line arguments.")


def snakemake(*args, workdir, timeout=300):
    """`snakemake -s Snakefile --directory workdir ARGS` as subprocess.run would run it, made by a
    fork of a process that has imported Snakemake once (tests/warm_fork.py)."""
    cmd = [str(SNAKEMAKE), "-s", str(ROOT / "Snakefile"), "--directory", str(workdir), *args]
    return warm_fork.run(cmd, env=ENV, timeout=timeout)


def job_counts(stdout: str) -> dict:
    """The 'Job stats' table of a dry run: {rule: count}."""
    counts = {}
    for line in stdout.splitlines():
        m = re.fullmatch(r"(\w+)\s+(\d+)", line.strip())
        if m:
            counts[m.group(1)] = int(m.group(2))
    return counts


# ----------------------------------------------------------------------------- bad configs
# every bad config is a case of tests/test_plan.py (in-process); one here shows that the plan's
# line reaches the user through Snakemake, alone, before any job
@pytest.mark.slow
def test_a_bad_config_stops_snakemake_with_one_line_before_any_job(tmp_path):
    edit, expected = BAD_CONFIGS["unknown variant key"]
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(_bad(edit), sort_keys=False))
    workdir = tmp_path / "wd"
    # a real run (not a dry run): the check must stop it before any job
    result = snakemake("all", "--cores", "1", f"--configfile={config}", workdir=workdir)
    lines = [line for line in (result.stdout + result.stderr).splitlines()
             if line.strip() and line != PROFILE_NOTICE]
    assert result.returncode == 1
    assert len(lines) == 1 and lines[0].startswith(f"config error: {expected}"), lines
    assert not (workdir / "results").exists()


# ------------------------------------------------------------------------------ the DAGs
def paper_train_runs() -> int:
    """Unique (variant with its hyperparameters, task, seed) of the paper's grid, every run at
    the same budget (2M steps, evaluation every 5000), written from the paper, not the config.

    gym       8 algorithms x 8 Gym tasks x 10 seeds                            = 640
    pybullet  (8 algorithms + TD3 d=1) x 4 PyBullet tasks x 10                 = 360
    dmc       8 algorithms x 8 DMC tasks x 10                                  = 640
    alpha     EBP alpha 0.05, 0.09, 0.13, w/ CVAE (alpha 0) x 2 tasks x 10     =  80
              (alpha 0.11 is EBP's default, TD3 is gym's: no new run)
    H         H 1, 5, 40 x 2 x 10 (H = 10 is EBP)                              =  60
    mu        mu 0.5, 1.5, w/o PGC x 2 x 10 (mu = 1.0 is EBP)                  =  60
    decay     decay_rate 0.93, 0.95, 0.99 x 2 x 10 (0.97 is EBP)               =  60
    noise     (EBP, TD3) x noise 1, 5, 10 % x 2 x 10 (0 % is gym's)            = 120
    guidance  EBP w/ KL x 8 Gym tasks x 10 (w/ MSE is EBP)                     =  80
    toy       (EBP, TD3) x ToyEnv x 10                                         =  20
    qcvae     EBP on HalfCheetah, Ant: gym's runs                              =   0
    cost      the 8 algorithms on HalfCheetah: gym's runs                      =   0
    readings  NNPG sampled anchors, whole buffer x 3 tasks x 10                =  60
              DDPG, EBP(DDPG) without target smoothing x 8 Gym tasks x 10      = 160
              SAC without the scale term, from one batch x 2 tasks x 10        =  40
              EBP with H_Q on the prior's z x 8 Gym tasks x 10                 =  80
    total                                                                      2460
    """
    algos = ["ddpg", "td3", "sac", "bac", "alh", "nnpg", "ebp_ddpg", "ebp"]
    gym = ["HalfCheetah-v5", "Ant-v5", "Hopper-v5", "Walker2d-v5", "Humanoid-v5",
           "BipedalWalker-v3", "InvertedDoublePendulum-v5", "InvertedPendulum-v5"]
    pybullet = ["HalfCheetahBulletEnv-v0", "AntBulletEnv-v0", "HopperBulletEnv-v0",
                "Walker2DBulletEnv-v0"]
    dmc = ["cartpole-swingup", "reacher-easy", "cheetah-run", "walker-walk", "reacher-hard",
           "walker-run", "hopper-hop", "hopper-stand"]
    ablation = ["HalfCheetah-v5", "Ant-v5"]
    ebp_defaults = {"alpha": 0.11, "H": 10, "mu": 1.0, "decay_rate": 0.97, "pgc": True,
                    "guidance": "mse", "reward_noise": 0.0}
    td3_defaults = {"policy_freq": 2, "reward_noise": 0.0}
    seeds = range(10)
    runs = set()

    def add(algo, tasks, **overrides):
        base = {"ebp": ebp_defaults, "td3": td3_defaults}.get(algo, {})
        hp = frozenset({**base, **overrides}.items())
        runs.update((algo, hp, t, s) for t in tasks for s in seeds)

    for a in algos:
        add(a, gym + pybullet + dmc)
    add("td3", pybullet, policy_freq=1)
    for alpha in (0.05, 0.09, 0.11, 0.13, 0.0):
        add("ebp", ablation, alpha=alpha)
    for h in (1, 5, 10, 40):
        add("ebp", ablation, H=h)
    for mu in (0.5, 1.0, 1.5):
        add("ebp", ablation, mu=mu)
    add("ebp", ablation, pgc=False)
    for rate in (0.93, 0.95, 0.97, 0.99):
        add("ebp", ablation, decay_rate=rate)
    for noise in (0.0, 0.01, 0.05, 0.1):
        add("ebp", ablation, reward_noise=noise)
        add("td3", ablation, reward_noise=noise)
    for guidance in ("mse", "kl"):
        add("ebp", gym, guidance=guidance)
    add("ebp", ["ToyEnv"])
    add("td3", ["ToyEnv"])
    add("ebp", ablation)                 # Q-value evolution
    for a in algos:
        add(a, ["HalfCheetah-v5"])       # runtime and memory
    fails = ["BipedalWalker-v3", "InvertedDoublePendulum-v5", "InvertedPendulum-v5"]
    add("nnpg", fails, anchor_source="sampled")
    add("nnpg", fails, nn_buffer_size=1_000_000)
    add("ddpg", gym, policy_noise=0.0)
    add("ebp_ddpg", gym, policy_noise=0.0)
    add("sac", ["Humanoid-v5", "InvertedPendulum-v5"], log_prob_scale_term=False)
    add("sac", ["Humanoid-v5", "InvertedPendulum-v5"], update_start="batch")
    add("ebp", gym, cvae_q_z="prior")
    return len(runs)


def test_paper_grid_arithmetic():
    assert paper_train_runs() == (640 + 360 + 640 + 80 + 60 + 60 + 60 + 120 + 80 + 20
                                  + 60 + 160 + 40 + 80) == 2460


@pytest.mark.slow
def test_paper_dag_builds_with_every_run_once(tmp_path):
    result = snakemake("all", "-n", "--quiet", "rules",
                       f"--configfile={ROOT / 'config/paper.yaml'}", workdir=tmp_path / "wd")
    assert result.returncode == 0, result.stderr[-3000:]
    counts = job_counts(result.stdout)
    assert counts["train"] == paper_train_runs()
    # one tidy table per experiment; every table and figure kind of the paper
    assert counts["tidy"] == 15
    assert counts["table_results"] == 4              # gym and the three readings
    for rule in ("table_hyperparameters", "table_results_vs_paper",
                 "table_runtime", "figure_toy_profile", "figure_q_values",
                 "figure_probability_of_improvement", "figure_aggregate_metrics",
                 "figure_performance_profiles"):
        assert counts[rule] == 1, rule
    assert counts["figure_ablation"] == 5            # alpha, H, mu, decay, noise
    assert counts["figure_learning_curves"] == 7     # gym, pybullet, dmc, guidance, readings


@pytest.mark.slow
def test_smoke_dag_groups_seeds(tmp_path):
    """smoke.yaml trains both seeds of a run in one process: one job per (variant, task).
    gym 8 + pybullet 9 (with TD3 d=1) + dmc 8 + the 20 ablation variants that are not EBP's
    or TD3's defaults (alpha 4, H 3, mu 3, decay 3, noise 6, KL 1) on HalfCheetah + ToyEnv 2
    + the plug-in example (TD3-LN) on the gym task."""
    result = snakemake("all", "-n", "--quiet", "rules",
                       f"--configfile={ROOT / 'config/smoke.yaml'}", workdir=tmp_path / "wd")
    assert result.returncode == 0, result.stderr[-3000:]
    assert job_counts(result.stdout)["train"] == 8 + 9 + 8 + 20 + 2 + 1


# --------------------------------------------------------------------------- lint, files
@pytest.mark.slow
def test_lint_is_clean(tmp_path):
    result = snakemake("--lint", workdir=ROOT)
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "Congratulations" in result.stdout + result.stderr


def test_conda_env_pins_match_the_lock():
    lock = dict(line.strip().split("==") for line in (ROOT / "environment.lock").read_text()
                .splitlines() if "==" in line)
    env = yaml.safe_load((ROOT / "workflow/envs/benchmark.yaml").read_text())
    pip = next(d["pip"] for d in env["dependencies"] if isinstance(d, dict))
    for pin in pip:
        name, version = pin.split("==")
        assert lock.get(name) == version, f"{pin}: environment.lock has {lock.get(name)}"


@pytest.mark.slow
def test_check_outputs_reports_missing_and_empty(tmp_path):
    good, empty = tmp_path / "a.md", tmp_path / "b.pdf"
    good.write_text("x")
    empty.write_text("")
    missing = tmp_path / "c.png"
    script = ROOT / "workflow/scripts/check_outputs.py"
    result = subprocess.run([sys.executable, str(script), str(good), str(empty), str(missing)],
                            capture_output=True, text=True)
    assert result.returncode == 1
    assert result.stderr.splitlines() == [f"empty: {empty}", f"missing: {missing}"]
    result = subprocess.run([sys.executable, str(script), str(good)], capture_output=True,
                            text=True)
    assert result.returncode == 0 and "all 1" in result.stdout


SHIPPED_CONFIGS = sorted(str(p.relative_to(ROOT)) for p in
                         [*ROOT.glob("config/*.yaml"), *ROOT.glob("config/examples/*.yaml"),
                          *ROOT.glob("studies/*/config.yaml")])


# The train rule's shell command as every finished run of the workflow was made with it. Its text
# is Snakemake's "code" rerun trigger (profiles/default/config.yaml): a change makes Snakemake
# delete the outputs of every finished train job in a user's results and train them again. What
# a job passes changes through the params (the plan's train_arguments), never through this text.
TRAIN_SHELL = (
    '"OMP_NUM_THREADS={threads} MKL_NUM_THREADS={threads} "\n'
    '        "PYTHONPATH={params.pythonpath:q}${{PYTHONPATH:+:$PYTHONPATH}} "\n'
    '        "{params.python:q} -m algorithms.train --algo {params.algo} --task {wildcards.task} "\n'
    '        "--seed {params.seeds} --steps {params.steps} {params.until} {params.overrides} '
    '{params.track} "\n'
    '        "--out {params.out:q} --threads {threads} --device {params.device} --diverged-ok "\n'
    '        "> {log:q} 2>&1"\n')


def test_the_train_rules_command_text_is_the_one_finished_runs_were_made_with():
    rule = (ROOT / "workflow" / "rules" / "train.smk").read_text()
    assert rule.split("    shell:\n        ", 1)[1] == TRAIN_SHELL


def test_every_config_is_checked():
    assert {"config/config.yaml", "config/smoke.yaml", "config/paper.yaml",
            "studies/ebp_mechanism/config.yaml", "studies/readings/config.yaml",
            "studies/first_column/config.yaml"} <= set(SHIPPED_CONFIGS)


@pytest.mark.parametrize("config", SHIPPED_CONFIGS)
def test_configs_match_the_schema(config):
    """Every shipped config (config/, config/examples/, each study's) parses and names only
    known keys (the full check runs in the DAG tests above)."""
    import jsonschema

    schema = yaml.safe_load((ROOT / "workflow/schemas/config.schema.yaml").read_text())
    cfg = yaml.safe_load((ROOT / config).read_text())
    jsonschema.validators.validator_for(schema)(schema).validate(cfg)


@pytest.mark.slow
def test_a_docs_or_analysis_change_never_retrains_a_finished_run(tmp_path):
    """Snakemake's rerun triggers on the train rule are its params and shell command: touching
    docs or analysis code leaves a finished run alone (docs/checkpoint.md, "In the workflow")."""
    cfg = {"variants": {"td3": {"algo": "td3"}},
           "train": {"set": {"hidden": 16, "batch_size": 8, "eval_episodes": 1}},
           "experiments": {"e": {"variants": ["td3"], "tasks": ["ToyEnv"], "seeds": [0],
                                 "budget": {"steps": 120, "eval_every": 60, "start_steps": 50}}}}
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    workdir = tmp_path / "wd"
    tidy = "results/tidy/e.csv"  # the run and its first reader, no table script
    first = snakemake(tidy, "--cores", "1", f"--configfile={config}", workdir=workdir)
    assert first.returncode == 0, first.stderr[-2000:]
    for path in (ROOT / "docs" / "ebp.md", ROOT / "analysis" / "tables.py"):
        os.utime(path)
    dry = snakemake(tidy, "-n", "--quiet", "rules", f"--configfile={config}", workdir=workdir)
    assert dry.returncode == 0 and "train" not in job_counts(dry.stdout), dry.stdout


@pytest.mark.slow
def test_a_plugin_from_outside_the_repository_runs_through_the_workflow(tmp_path):
    """`plugins:` names a folder the repository does not know; the plug-in trains, and shows in
    the results table, the hyperparameter table and as a probability-of-improvement target."""
    workdir = tmp_path / "wd"
    (workdir / "my_algos").mkdir(parents=True)
    shutil.copyfile(ROOT / "examples" / "td3_layernorm.py", workdir / "my_algos" / "my_ln.py")
    cfg = {"plugins": ["my_algos"],
           "analysis": {"target": ["ln", "td3"], "poi_reps": 50},
           "variants": {"td3": {"algo": "td3"}, "ln": {"algo": "my_ln:TD3LayerNorm"}},
           "train": {"seeds_per_job": 2,
                     "set": {"hidden": 16, "batch_size": 8, "eval_episodes": 1}},
           "experiments": {"e": {"variants": ["td3", "ln"], "tasks": ["InvertedPendulum-v5"],
                                 "seeds": [0, 1],
                                 "budget": {"steps": 120, "eval_every": 60, "start_steps": 50},
                                 "tables": ["results"],
                                 "figures": ["probability_of_improvement"]}}}
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    checked = ["tables/e_results.md", "tables/hyperparameters.md",
               "figures/probability_of_improvement.csv"]  # asked for alone: no other job
    done = snakemake(*[f"results/{rel}" for rel in checked], "--cores", "2",
                     f"--configfile={config}", workdir=workdir)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    results = workdir / "results"
    assert "TD3-LN" in (results / "tables" / "e_results.md").read_text()
    assert "TD3-LN" in (results / "tables" / "hyperparameters.md").read_text()
    poi = (results / "figures" / "probability_of_improvement.csv").read_text()
    assert "gym,ln,td3," in poi and "gym,td3,ln," in poi


def toy_td3_study(tmp_path, steps, eval_every, seeds, train):
    """A one-experiment config (TD3 on ToyEnv, start_steps 50) written to tmp_path: returns
    (config path, workdir, the run's folder under workdir/results/runs)."""
    cfg = {"variants": {"td3": {"algo": "td3"}}, "train": train,
           "experiments": {"e": {"variants": ["td3"], "tasks": ["ToyEnv"], "seeds": seeds,
                                 "budget": {"steps": steps, "eval_every": eval_every,
                                            "start_steps": 50}}}}
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    workdir = tmp_path / "wd"
    run = workdir / "results" / "runs" / "ToyEnv" / "td3" / f"steps{steps}-eval{eval_every}-start50"
    return config, workdir, run

@pytest.mark.slow
def test_a_run_stopped_behind_snakemakes_back_is_named_and_resumes_once_its_run_json_goes(tmp_path):
    """The state a signal to a job's shell and training process leaves (docs/checkpoint.md,
    "Stopping one job by hand"): run.json `running` with `interrupted`, a checkpoint, no
    Snakemake record. Snakemake takes the outputs as done; the plan names the run in one warning
    line, and deleting run.json makes the job resume from the checkpoint."""
    import json
    import signal
    import time

    steps, sets = 1000, {"hidden": 16, "batch_size": 8, "eval_episodes": 1,
                         "checkpoint_every": 200}
    config, workdir, group = toy_td3_study(tmp_path, steps, 500, [0], {"set": sets})
    # the job's own command, run by hand and stopped by SIGTERM after its first checkpoint
    proc = warm_fork.Forked(
        [sys.executable, "-m", "algorithms.train", "--algo", "td3", "--task", "ToyEnv", "--seed",
         "0", "--steps", str(steps), "--out", str(group), "--threads", "1",
         "--set", *[f"{k}={v}" for k, v in {**sets, "eval_every": 500, "start_steps": 50}.items()]],
        cwd=ROOT)
    deadline = time.time() + 120
    while not list((group / "checkpoint").glob("*/ckpt-*.pt")) and proc.poll() is None:
        assert time.time() < deadline, "no checkpoint within 120 s"
        time.sleep(0.02)
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    record = json.loads((group / "seed0" / "run.json").read_text())
    assert record["status"] == "running" and record["interrupted"]["signal"] == "SIGTERM"

    target = f"results/runs/ToyEnv/td3/steps{steps}-eval500-start50/seed0/run.json"
    dry = snakemake(target, "-n", "--quiet", "rules", f"--configfile={config}", workdir=workdir)
    assert dry.returncode == 0, dry.stderr[-2000:]
    assert "train" not in job_counts(dry.stdout)  # the trap: the outputs look done
    warnings = [line for line in dry.stderr.splitlines() if line.startswith("warning: ")]
    assert len(warnings) == 1, dry.stderr[-2000:]
    assert f"results/runs/ToyEnv/td3/steps{steps}-eval500-start50/seed0" in warnings[0]
    assert f"SIGTERM at step {record['interrupted']['step']}" in warnings[0]

    (group / "seed0" / "run.json").unlink()
    done = snakemake(target, "--cores", "1", f"--configfile={config}", workdir=workdir)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "warning: " not in done.stderr
    finished = json.loads((group / "seed0" / "run.json").read_text())
    assert finished["status"] == "finished" and len(finished["resumes"]) == 1
    assert finished["resumes"][0]["step"] == record["interrupted"]["step"]


@pytest.mark.slow
def test_a_finished_run_made_with_other_settings_stops_the_plan_and_is_kept(tmp_path):
    """A variant's `set` edited (or a default changed) after its run finished: Snakemake would
    take the old outputs as done and table them under settings they were not made with. The
    plan stops in one line naming the run and the setting, before any job, and leaves the run's
    files as they were; stating the run's own value (here the default) is accepted."""
    steps, sets = 300, {"hidden": 16, "batch_size": 8, "eval_episodes": 1}
    config, workdir, group = toy_td3_study(tmp_path, steps, 150, [0], {"set": sets})
    target = f"results/runs/ToyEnv/td3/steps{steps}-eval150-start50/seed0/run.json"
    done = snakemake(target, "--cores", "1", f"--configfile={config}", workdir=workdir)
    assert done.returncode == 0, done.stderr[-2000:]
    seed_dir = group / "seed0"
    files = {p.name: p.read_bytes() for p in seed_dir.iterdir() if p.is_file()}

    def plan_with(variant_set):
        cfg = yaml.safe_load(config.read_text())
        cfg["variants"]["td3"]["set"] = variant_set
        config.write_text(yaml.safe_dump(cfg))
        return snakemake(target, "-n", "--quiet", "rules", f"--configfile={config}",
                         workdir=workdir)

    edited = plan_with({"tau": 0.01})
    assert edited.returncode != 0
    errors = [line for line in edited.stderr.splitlines() if line.startswith("config error")]
    assert len(errors) == 1, edited.stderr[-2000:]
    assert f"steps{steps}-eval150-start50/seed0/run.json ended with other settings" in errors[0]
    assert "variant 'td3'" in errors[0] and "'tau' is 0.005 there, 0.01 here" in errors[0]
    assert {p.name: p.read_bytes() for p in seed_dir.iterdir() if p.is_file()} == files

    stated = plan_with({"tau": 0.005})  # the run's value, stated: the same run
    assert stated.returncode == 0, stated.stderr[-2000:]
    assert "train" not in job_counts(stated.stdout)
    # a default changed since the run, a key the run predates, train.set keys: in-process
    # (tests/test_plan.py, test_the_audit_reads_a_run_as_it_ran)


@pytest.mark.slow
def test_one_seed_per_job_trains_the_seeds_of_a_run_side_by_side(tmp_path):
    """train.seeds_per_job = 1 (the paper, mechanism and readings configs) gives every seed of
    a run its own job with the same --out: with 2 cores both train at once, each with its own
    lock and checkpoint folder (one lock per folder refused the second job, exit 5)."""
    import json

    steps = 1500
    config, workdir, run = toy_td3_study(
        tmp_path, steps, 500, [0, 1], {"seeds_per_job": 1, "set": {
            "hidden": 16, "batch_size": 8, "eval_episodes": 1, "checkpoint_every": 300}})
    targets = [str((run / f"seed{s}" / "run.json").relative_to(workdir)) for s in (0, 1)]
    done = snakemake(*targets, "--cores", "2", f"--configfile={config}", workdir=workdir)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    spans = []
    for seed in (0, 1):
        path = run / f"seed{seed}" / "run.json"
        record = json.loads(path.read_text())
        assert record["status"] == "finished" and record["seeds_in_process"] == [seed]
        spans.append((path.stat().st_mtime - record["wall_s"], path.stat().st_mtime))
    assert max(s for s, _ in spans) < min(e for _, e in spans), "the two jobs did not overlap"
    assert not list((run / "checkpoint").iterdir())  # both group folders removed


def test_a_pinned_bundle_is_imported_and_its_full_id_travels(tmp_path):
    """imports: [{path, id}] with the bundle's own id plans as a plain path does."""
    real = hand_bundles()
    cfg = {**minimal_config(), "imports": [{"path": str(BUNDLES / "good.zip"), "id": real}]}
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    dry = snakemake("all", "-n", "--quiet", "rules", f"--configfile={config}",
                    workdir=tmp_path / "wd")
    assert dry.returncode == 0, dry.stderr[-2000:]
    assert job_counts(dry.stdout)["train"] == 4
    assert not (tmp_path / "wd" / "results").exists()  # a dry run takes no lock, writes nothing


def test_a_second_workflow_on_a_results_folder_in_use_stops_before_any_job(tmp_path):
    """Two Snakemake processes from different --directory with one `results:`: Snakemake's own
    locks (per working directory) do not see each other, so the plan's lock in the results
    folder does. Here the test process holds it, as the first workflow's Snakemake would."""
    import fcntl

    shared = tmp_path / "shared"
    shared.mkdir()
    cfg = {"results": str(shared), "variants": {"td3": {"algo": "td3"}},
           "train": {"set": {"hidden": 16, "batch_size": 8, "eval_episodes": 1}},
           "experiments": {"e": {"variants": ["td3"], "tasks": ["ToyEnv"], "seeds": [0],
                                 "budget": {"steps": 120, "eval_every": 60,
                                            "start_steps": 50}}}}
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    with open(shared / ".workflow.lock", "a+") as held:
        fcntl.lockf(held, fcntl.LOCK_EX | fcntl.LOCK_NB)
        held.write("pid 1 on elsewhere, working directory /first, since then\n")
        held.flush()
        second = snakemake("tables", "--cores", "1", f"--configfile={config}",
                           workdir=tmp_path / "second")
        dry = snakemake("tables", "-n", "--quiet", "rules", f"--configfile={config}",
                        workdir=tmp_path / "third")
    assert second.returncode == 1, second.stderr[-2000:]
    errors = [ln for ln in (second.stdout + second.stderr).splitlines() if "error" in ln.lower()]
    assert errors == [f"config error: results folder {shared} is in use by another Snakemake "
                      "(pid 1 on elsewhere, working directory /first, since then); nothing was "
                      "started. Wait for it to end, or give this workflow another `results:` "
                      "(docs/workflow.md)"], second.stderr[-2000:]
    assert "Traceback" not in second.stderr
    assert sorted(p.name for p in shared.iterdir()) == [".workflow.lock"]  # no job ran
    assert dry.returncode == 0 and job_counts(dry.stdout)["train"] == 1  # a dry run may plan
    # the lock released (the first workflow ended): the same workflow runs (its claims table
    # asked for), and holds it
    done = snakemake(str(shared / "tables" / "claims.md"), "--cores", "1",
                     f"--configfile={config}", workdir=tmp_path / "second")
    assert done.returncode == 0, done.stderr[-2000:]
    assert (shared / "tables" / "claims.md").is_file()
    assert "working directory " + str(tmp_path / "second") in (shared / ".workflow.lock").read_text()
