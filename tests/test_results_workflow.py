"""The three stories of docs/results.md through the real workflow: rebuild a grid's tables from
its bundle in a folder with no runs (zero train jobs, byte-identical table CSVs), merge two
halves of a grid, refuse a conflict until import_prefer names the winner, and show an outside
curve set in the probability-of-improvement figure."""
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pytest
import yaml

from tests.test_workflow import job_counts, snakemake

ROOT = Path(__file__).resolve().parents[1]
CONFIG = {
    "analysis": {"target": "td3", "poi_reps": 50, "aggregate_reps": 50, "profile_reps": 50},
    "variants": {"td3": {"algo": "td3"}, "ddpg": {"algo": "ddpg"},
                 "ebp": {"algo": "ebp", "set": {"cvae_hidden": 16}}},
    "train": {"set": {"hidden": 16, "batch_size": 8, "eval_episodes": 1, "diag_every": 20}},
    "experiments": {"e": {"variants": ["td3", "ddpg"], "tasks": ["ToyEnv"], "seeds": [0, 1],
                          "budget": {"steps": 120, "eval_every": 60, "start_steps": 50},
                          "tables": ["results", "runtime"],
                          "figures": ["learning_curves", "probability_of_improvement"]},
                    # the tables and figures that read diagnostics and run.json
                    "m": {"variants": ["ebp"], "tasks": ["ToyEnv"], "seeds": [0],
                          "budget": {"steps": 120, "eval_every": 60, "start_steps": 50},
                          "tables": ["mechanism"], "figures": ["mechanism", "q_values",
                                                               "toy_profile"]}},
}
TABLES = ["tables/e_results.csv", "tables/e_runtime.csv", "tables/claims.csv",
          "tables/m_mechanism.csv", "figures/e_learning_curves.csv",
          "figures/probability_of_improvement.csv", "figures/m_mechanism.csv",
          "figures/m_q_values.csv", "figures/m_toy_profile.csv"]

# what the merge and the plug-in bundle compare, asked for alone: no other table or figure job
COMPARED = ("tables/e_results.csv", "figures/e_learning_curves.csv")
COMPARED_TARGETS = [f"results/{rel}" for rel in COMPARED]


def write_config(folder: Path, **extra) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "config.yaml"
    path.write_text(yaml.safe_dump({**CONFIG, **extra}))
    return path


def run_ok(*args, workdir):
    done = snakemake(*args, "--cores", "2", "--quiet", "rules", workdir=workdir, timeout=600)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    return done


@pytest.fixture(scope="module")
def grid(tmp_path_factory):
    """A folder that trained the grid and exported it with `snakemake export`."""
    wd = tmp_path_factory.mktemp("grid")
    config = write_config(wd)
    run_ok("all", f"--configfile={config}", workdir=wd)
    run_ok("export", f"--configfile={config}", workdir=wd)
    return wd


def bundle_cli(*args):
    done = subprocess.run([sys.executable, "-m", "analysis.bundle", *args], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return done


def assert_same_outputs(a: Path, b: Path):
    for rel in TABLES:
        assert (a / "results" / rel).read_bytes() == (b / "results" / rel).read_bytes(), rel


@pytest.mark.slow
def test_a_bundle_rebuilds_the_tables_without_training(grid, tmp_path):
    bundle = grid / "results" / "export" / "bundle.zip"
    wd = tmp_path / "laptop"
    config = write_config(wd, imports=[str(bundle)])
    # the plan a real run logs before its first job (its Job stats, as a dry run's)
    done = run_ok("all", f"--configfile={config}", workdir=wd)
    counts = job_counts(done.stdout + done.stderr)
    assert "train" not in counts and "tidy" in counts
    assert_same_outputs(grid, wd)
    assert not (wd / "results" / "runs").exists()  # read in place, nothing unpacked
    sources = (wd / "results" / "tables" / "e_results.sources.json").read_text()
    assert '"local_runs": 0' in sources and str(bundle) in sources


@pytest.mark.slow
def test_two_halves_merge_into_the_whole_and_a_conflict_needs_a_winner(grid, tmp_path):
    results = grid / "results"
    halves = [tmp_path / "seed0.zip", tmp_path / "seed1.zip"]
    bundle_cli("export", str(results), str(halves[0]), "--seeds", "0")
    bundle_cli("export", str(results), str(halves[1]), "--seeds", "1")
    wd = tmp_path / "merged"
    config = write_config(wd, imports=[str(h) for h in halves])
    # all of it planned (experiment m's one run is in one half only), the compared files built
    assert "train" not in job_counts(run_ok("all", "-n", f"--configfile={config}",
                                            workdir=wd).stdout)
    run_ok(*COMPARED_TARGETS, f"--configfile={config}", workdir=wd)
    for rel in COMPARED:
        assert (results / rel).read_bytes() == (wd / "results" / rel).read_bytes(), rel

    # the same run with another result: refused before any job, then resolved
    other = tmp_path / "other"
    (other / "runs").mkdir(parents=True)
    subprocess.run(["cp", "-r", str(results / "runs" / "ToyEnv"), str(other / "runs")], check=True)
    ev = next((other / "runs" / "ToyEnv" / "td3").glob("*/seed0/eval.csv"))
    ev.write_text(ev.read_text().replace("\n60,", "\n60,7", 1))
    clash = tmp_path / "clash.zip"
    bundle_cli("export", str(other), str(clash), "--seeds", "0", "--variants", "td3")
    wd2 = tmp_path / "conflict"
    config = write_config(wd2, imports=[str(halves[0]), str(clash)])
    dry = snakemake("all", "-n", f"--configfile={config}", workdir=wd2)
    lines = [ln for ln in dry.stdout.splitlines() + dry.stderr.splitlines() if "config error" in ln]
    assert dry.returncode != 0 and len(lines) == 1, dry.stderr[-2000:]
    assert "ToyEnv/td3 seed 0 differs between" in lines[0] and "clash.zip" in lines[0]
    config = write_config(wd2, imports=[str(halves[0]), str(clash)], import_prefer=[str(clash)])
    counts = job_counts(run_ok("all", "-n", f"--configfile={config}", workdir=wd2).stdout)
    assert counts.get("train") == 2  # seed 1 of both variants: in no bundle of this config


@pytest.mark.slow
def test_outside_curves_join_the_tables_and_the_probability_of_improvement(grid, tmp_path):
    wd = tmp_path / "outside"
    wd.mkdir()
    rows = ["suite,task,algorithm,seed,step,return"]
    for seed, final in ((0, 5.0), (1, 6.0), (2, 7.0)):
        rows += [f"toy,ToyEnv,sac,{seed},0,0", f"toy,ToyEnv,sac,{seed},60,{final / 2}",
                 f"toy,ToyEnv,sac,{seed},120,{final}"]
    (wd / "zoo.csv").write_text("\n".join(rows) + "\n")
    (wd / "zoo.yaml").write_text("name: zoo\nsource: a made-up suite for this test\n"
                                 "protocol: 1 episode every 60 steps\ncitation: nobody\n")
    experiments = {"e": {**CONFIG["experiments"]["e"], "curves": ["zoo"]}}
    config = write_config(wd, imports=[str(grid / "results" / "export" / "bundle.zip")],
                          curves=["zoo.yaml"], experiments=experiments)
    # what is checked below, asked for alone: no other table or figure job
    run_ok("results/figures/probability_of_improvement.csv", "results/tables/e_results.md",
           f"--configfile={config}", workdir=wd)
    poi = pd.read_csv(wd / "results" / "figures" / "probability_of_improvement.csv")
    assert "sac@zoo" in set(poi["baseline"])
    table = (wd / "results" / "tables" / "e_results.md").read_text()
    assert "SAC (zoo)" in table and "5 ± 1" not in table  # its own 3 seeds: mean 6, std 1
    assert "6 ± 1" in table
    sources = (wd / "results" / "figures" / "probability_of_improvement.sources.json").read_text()
    assert '"name": "zoo"' in sources


@pytest.mark.slow
def test_a_bundle_of_plugin_runs_rebuilds_where_the_plugin_is_not_installed(tmp_path):
    import shutil

    made = tmp_path / "made"
    (made / "my_algos").mkdir(parents=True)
    shutil.copyfile(ROOT / "examples" / "td3_layernorm.py", made / "my_algos" / "my_ln.py")
    experiments = {"e": {**CONFIG["experiments"]["e"], "variants": ["ln"], "seeds": [0],
                         "tables": ["results"], "figures": ["learning_curves"]}}
    plugin = {"variants": {"ln": {"algo": "my_ln:TD3LayerNorm", "label": "TD3-LN"}},
              "experiments": experiments}
    config = write_config(made, plugins=["my_algos"], **plugin)
    run_ok(*COMPARED_TARGETS, f"--configfile={config}", workdir=made)
    run_ok("export", f"--configfile={config}", workdir=made)
    bundle = made / "results" / "export" / "bundle.zip"
    # elsewhere: no my_algos folder, no plugins key
    wd = tmp_path / "elsewhere"
    config = write_config(wd, imports=[str(bundle)], **plugin)
    # every table and figure where the plug-in is not installed (settings and hyperparameters
    # read its table from the runs: common.smk, analysis/settings_table.py)
    done = run_ok("all", f"--configfile={config}", workdir=wd)
    counts = job_counts(done.stdout + done.stderr)
    assert "train" not in counts and "table_settings" in counts
    for rel in COMPARED:
        assert (made / "results" / rel).read_bytes() == (wd / "results" / rel).read_bytes(), rel
    # a run no bundle holds cannot train without the plug-in: one error line
    more = {"e": {**experiments["e"], "seeds": [0, 1]}}
    config = write_config(tmp_path / "more", imports=[str(bundle)],
                          **{**plugin, "experiments": more})
    dry = snakemake("all", "-n", f"--configfile={config}", workdir=tmp_path / "more")
    lines = [ln for ln in (dry.stdout + dry.stderr).splitlines() if "config error" in ln]
    assert dry.returncode != 0 and len(lines) == 1
    assert "variant 'ln'" in lines[0] and "no bundle of imports holds its run on ToyEnv, seed 1" \
        in lines[0]
