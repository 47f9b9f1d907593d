"""Algorithms from outside the repository (algorithms/plugin.py, docs/own_algorithm.md): the worked
single-seed example trains through the CLI, resumes bit-identically after SIGKILL, its members
are independent; member-axis plug-ins load as they are; every faulty plug-in is one line."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from algorithms import cli, registry
from algorithms.train import train
from tests import warm_fork

REPO = Path(__file__).resolve().parents[1]
EXAMPLE = "examples.td3_layernorm:TD3LayerNorm"
SETS = {"hidden": 16, "batch_size": 16, "start_steps": 100, "eval_every": 100,
        "eval_episodes": 1, "diag_every": 50}


def hp(**extra):
    return registry.resolve(EXAMPLE, {**SETS, "steps": 300, **extra})


def files(folder, names=("eval.csv", "diagnostics.csv")):
    """The CSVs without the wall-clock column."""
    out = {}
    for name in names:
        rows = (Path(folder) / name).read_text().splitlines()
        header = rows[0].split(",")
        keep = [i for i, c in enumerate(header) if c != "wall_s"]
        out[name] = [",".join(r.split(",")[i] for i in keep) for r in rows]
    return out


def test_the_example_is_a_single_seed_agent_with_its_own_name():
    cls = registry.agent_class(EXAMPLE)
    assert cls.PLAIN.__name__ == "TD3LayerNorm" and registry.display_name(EXAMPLE) == "TD3-LN"
    assert registry.resolve(EXAMPLE, {"tau": "0.01"})["tau"] == 0.01
    with pytest.raises(registry.ConfigError, match="unknown hyperparameter 'alpha'"):
        registry.resolve(EXAMPLE, {"alpha": "0.1"})
    with pytest.raises(registry.ConfigError, match="bad value 0 for 'hidden': must be >= 1"):
        registry.resolve(EXAMPLE, {"hidden": "0"})


def test_a_single_seed_plugins_former_defaults_reach_the_recorded_runs(monkeypatch):
    plain = registry.agent_class(EXAMPLE).PLAIN
    assert registry.as_recorded(EXAMPLE, {}) == {}
    monkeypatch.setattr(plain, "FORMER_DEFAULTS", {"tau": 0.01}, raising=False)
    assert registry.as_recorded(EXAMPLE, {}) == {"tau": 0.01}
    assert registry.as_recorded(EXAMPLE, {"tau": 0.005}) == {"tau": 0.005}


def test_a_member_axis_class_loads_as_it_is():
    from algorithms.td3 import TD3
    assert registry.agent_class("algorithms.td3:TD3") is TD3


def test_members_are_independent_and_the_cli_trains_it(tmp_path):
    alone, pair = tmp_path / "alone", tmp_path / "pair"
    train(EXAMPLE, "InvertedPendulum-v5", [0], hp(), alone, progress=False)
    cli.main(["--algo", EXAMPLE, "--task", "InvertedPendulum-v5", "--seed", "0", "1", "--steps",
              "300", "--out", str(pair), "--set", *[f"{k}={v}" for k, v in SETS.items()]])
    assert files(alone / "seed0") == files(pair / "seed0")   # seed 0 does not see seed 1
    assert files(pair / "seed0") != files(pair / "seed1")
    record = json.loads((pair / "seed1" / "run.json").read_text())
    assert record["algo"] == EXAMPLE and record["status"] == "finished"
    assert record["hyperparams"]["hidden"] == 16
    diagnostics = (pair / "seed0" / "diagnostics.csv").read_text().splitlines()[0]
    assert diagnostics.split(",")[:3] == ["step", "critic_loss", "actor_loss"]


def test_a_sigkilled_run_resumes_to_the_same_csvs(tmp_path):
    args = [sys.executable, "-m", "algorithms.train", "--algo", EXAMPLE, "--task", "ToyEnv",
            "--seed", "0", "1", "--steps", "400", "--set",
            *[f"{k}={v}" for k, v in {**SETS, "checkpoint_every": 100}.items()]]
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    ref, out = tmp_path / "ref", tmp_path / "out"
    # the uninterrupted run in this process (test_members_are_independent_and_the_cli_trains_it:
    # the CLI and train() write the same files), the killed one through the CLI
    train(EXAMPLE, "ToyEnv", [0, 1], hp(steps=400, checkpoint_every=100), ref, progress=False)
    proc = warm_fork.Forked(args + ["--out", str(out)], env=env, cwd=REPO)
    deadline = time.time() + 240
    while time.time() < deadline:  # wait for a checkpoint past the first one, then SIGKILL
        if list((out / "checkpoint").glob("*/ckpt-00000000020*.json")) or proc.poll() is not None:
            break
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "checkpoint").is_dir(), "killed before its first checkpoint"
    warm_fork.run(args + ["--out", str(out)], check=True, env=env, cwd=REPO, timeout=300)
    for seed in ("seed0", "seed1"):
        assert files(ref / seed) == files(out / seed)
        record = json.loads((out / seed / "run.json").read_text())
        assert record["status"] == "finished" and record["resumes"]
    assert (ref / "seed0" / "value_profile.csv").read_text() == \
        (out / "seed0" / "value_profile.csv").read_text()


# ---- faulty plug-ins: one line each ------------------------------------------------------------
PLUGIN = textwrap.dedent('''
    import torch

    HP = {"start_steps": (10, "random steps", ">= 0"), "batch_size": (8, "batch", ">= 1")}


    class NoTrainStep:
        HYPERPARAMS = HP

        def __init__(self, *a):
            pass

        def act(self, obs, explore):
            return torch.zeros(1)

        def state_dict(self):
            return {}

        def load_state_dict(self, state):
            pass


    class BadEntry(NoTrainStep):
        HYPERPARAMS = {**HP, "lr": 3e-4}

        def train_step(self, batch, step):
            return {}


    class BadRange(BadEntry):
        HYPERPARAMS = {**HP, "lr": (0.0, "rate", "> 0")}


    class NoBatchSize(BadEntry):
        HYPERPARAMS = {"start_steps": (10, "random steps", ">= 0")}
''')


@pytest.fixture
def plugin_folder(tmp_path, monkeypatch):
    (tmp_path / "my_plugins.py").write_text(PLUGIN)
    (tmp_path / "broken_plugin.py").write_text("import not_a_module_anywhere\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return tmp_path


@pytest.mark.parametrize("name, message", [
    ("td4", "unknown algorithm 'td4'; known algorithms: ddpg"),
    ("my plugins:Thing", "is neither a built-in algorithm nor 'package.module:Class'"),
    ("no_such_module:Agent", "plug-in module 'no_such_module' does not import"),
    ("broken_plugin:Agent", "does not import (ModuleNotFoundError"),
    ("my_plugins:Missing", "has no class 'Missing'"),
    ("my_plugins:NoTrainStep", "lacks the single-seed method(s) train_step"),
    ("my_plugins:BadEntry", "HYPERPARAMS['lr'] must be (default, doc)"),
    ("my_plugins:BadRange", "the default 0.0 is outside > 0"),
    ("my_plugins:NoBatchSize", "lacks 'batch_size', which the training loop reads"),
])
def test_faulty_plugins_are_one_line(plugin_folder, name, message, capsys, tmp_path):
    with pytest.raises(registry.ConfigError) as error:
        registry.agent_class(name)
    assert message in str(error.value) and "\n" not in str(error.value)
    with pytest.raises(SystemExit) as code:  # and the CLI stops before writing anything
        cli.main(["--algo", name, "--task", "ToyEnv", "--out", str(tmp_path / "out")])
    assert message in str(code.value.code) and not (tmp_path / "out").exists()


def test_a_plugin_not_installed_is_refused_before_torch_is_imported():
    """The plan names such a variant's runs from bundles (workflow/plan.py): telling it is not
    installed must not cost the torch import (1.3 s a snakemake start)."""
    probe = ("import sys\nfrom algorithms import registry\n"
             "try:\n    registry.agent_class('no_such_module:Agent')\n"
             "except registry.ConfigError as error:\n    print(error)\n"
             "print('torch' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", probe], cwd=REPO, capture_output=True,
                          text=True, check=True)
    message, torch_loaded = done.stdout.splitlines()
    assert "plug-in module 'no_such_module' does not import" in message
    assert torch_loaded == "False"
