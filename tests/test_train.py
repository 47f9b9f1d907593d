"""The shared training loop and its CLI: real short runs, determinism, bad input."""
import csv
import json
import subprocess
import sys

import pytest

from algorithms import registry
from algorithms.train import train
from tests import warm_fork
from tests.helpers import small_hp


def read_eval(path):
    with open(path) as f:
        return list(csv.DictReader(f))


def run_cli(*args, timeout=120):
    return warm_fork.run([sys.executable, "-m", "algorithms.train", *args], timeout=timeout)


@pytest.mark.parametrize("algo", ["td3", "ddpg"])
def test_short_real_run_writes_all_three_files(tmp_path, algo):
    hp = small_hp(algo, steps=300, start_steps=100, eval_every=100, eval_episodes=2, diag_every=50)
    folders = train(algo, "InvertedPendulum-v5", [0], hp, tmp_path, progress=False)
    folder = folders[0]
    rows = read_eval(folder / "eval.csv")
    assert [int(r["step"]) for r in rows] == [0, 100, 200, 300]
    assert all(len(r["returns"].split(";")) == 2 for r in rows)
    with open(folder / "diagnostics.csv") as f:
        diag = list(csv.DictReader(f))
    assert [int(r["step"]) for r in diag] == [150, 200, 250, 300]  # updates start after 100
    assert {"critic_loss", "actor_loss", "q_mean"} <= set(diag[0])
    record = json.loads((folder / "run.json").read_text())
    assert record["status"] == "finished" and record["steps_done"] == 300
    assert record["hyperparams"]["hidden"] == 16 and record["torch_threads"] == 1
    assert record["versions"]["torch"].startswith("2.13") and record["device"] == "cpu"


def test_same_seed_gives_identical_eval_csv(tmp_path):
    hp = small_hp("td3", steps=300, start_steps=100, eval_every=100, eval_episodes=2)
    first = train("td3", "Hopper-v5", [3], hp, tmp_path / "a", progress=False)[0]
    second = train("td3", "Hopper-v5", [3], hp, tmp_path / "b", progress=False)[0]
    strip = lambda rows: [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]
    a, b = strip(read_eval(first / "eval.csv")), strip(read_eval(second / "eval.csv"))
    assert a == b
    other = train("td3", "Hopper-v5", [4], hp, tmp_path / "c", progress=False)[0]
    assert strip(read_eval(other / "eval.csv")) != a


def test_several_seeds_write_one_folder_each(tmp_path):
    hp = small_hp("td3", steps=200, start_steps=100, eval_every=100, eval_episodes=1)
    folders = train("td3", "InvertedPendulum-v5", [0, 1, 2], hp, tmp_path, progress=False)
    assert [f.name for f in folders] == ["seed0", "seed1", "seed2"]
    returns = [read_eval(f / "eval.csv")[-1]["returns"] for f in folders]
    assert len(set(returns)) > 1  # different seeds, different runs


def test_cli_writes_eval_rows_at_the_requested_steps(tmp_path):
    result = run_cli("--algo", "td3", "--task", "InvertedPendulum-v5", "--seed", "0",
                     "--steps", "400", "--set", "start_steps=100", "eval_every=200", "hidden=16",
                     "eval_episodes=1", "--out", str(tmp_path))
    assert result.returncode == 0, result.stderr
    rows = read_eval(tmp_path / "seed0" / "eval.csv")
    assert [int(r["step"]) for r in rows] == [0, 200, 400]


@pytest.mark.parametrize("args, message", [
    (["--algo", "nope", "--task", "Hopper-v5"], "unknown algorithm 'nope'; known algorithms: ddpg"),
    (["--algo", "td3", "--task", "Nope-v0"], "unknown task 'Nope-v0'; known tasks: HalfCheetah-v5"),
    (["--algo", "td3", "--task", "Hopper-v5", "--steps", "-5"], "bad value -5 for 'steps'"),
    (["--algo", "td3", "--task", "Hopper-v5", "--set", "hidden"], "malformed --set 'hidden'"),
    (["--algo", "td3", "--task", "Hopper-v5", "--set", "bogus=1"], "unknown hyperparameter 'bogus'"),
    (["--algo", "td3", "--task", "Hopper-v5", "--set", "hidden=wide"], "bad value 'wide' for 'hidden'"),
    (["--algo", "td3"], "the following arguments are required: --task"),
    # numbers beyond their key's type (docs/checkpoint.md), threads beyond the cores
    (["--algo", "td3", "--task", "Hopper-v5", "--set", "hidden=inf"],
     "bad value 'inf' for 'hidden': expected int"),
    (["--algo", "td3", "--task", "Hopper-v5", "--set", "batch_size=1e400"],
     "bad value '1e400' for 'batch_size': expected int"),
    (["--algo", "td3", "--task", "Hopper-v5", "--set", "buffer_size=inf"],
     "bad value 'inf' for 'buffer_size': expected int"),
    (["--algo", "td3", "--task", "Hopper-v5", "--set", "actor_lr=inf"],
     "bad value inf for 'actor_lr': must be > 0, finite"),
    (["--algo", "td3", "--task", "Hopper-v5", "--threads", "100000"],
     "bad --threads 100000: must be in [1, "),
    (["--algo", "td3", "--task", "Hopper-v5", "--threads", "0"], "bad --threads 0: must be in [1, "),
])
def test_bad_cli_input_is_one_clear_line(tmp_path, args, message):
    result = run_cli(*args, "--out", str(tmp_path), timeout=60)
    assert result.returncode != 0
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, result.stderr
    assert message in lines[0]
    assert not (tmp_path / "seed0").exists()


def test_a_bad_command_is_refused_before_torch_is_imported(tmp_path):
    """The checks come first (algorithms/cli.py): a bad command costs no torch import."""
    probe = ("import sys, runpy\nsys.argv = ['train', '--algo', 'td3', '--task', 'Hopper-v5', "
             f"'--set', 'tau=-1', '--out', {str(tmp_path)!r}]\n"
             "try:\n    runpy.run_module('algorithms.train', run_name='__main__')\n"
             "except SystemExit as stop:\n    print(stop.code, 'torch' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                          timeout=60)
    assert done.stdout.split()[-1:] == ["False"], done.stdout + done.stderr
    assert "bad value -1.0 for 'tau'" in done.stdout


def test_resolve_types_and_defaults():
    hp = registry.resolve("td3", {"start_steps": "1e4", "tau": "0.01", "steps": 5})
    assert hp["start_steps"] == 10_000 and hp["tau"] == 0.01 and hp["steps"] == 5
    assert registry.resolve("td3", {})["policy_freq"] == 2
    assert registry.resolve("ddpg", {})["n_critics"] == 1
    with pytest.raises(registry.ConfigError, match="expected int"):
        registry.resolve("td3", {"batch_size": "2.5"})
