"""The single-seed plug-in contract as docs/own_algorithm.md states it: what `act` may return,
out-of-bounds actions clipped with one warning line, when updates start and how many, the
types the plug-in receives."""
import os
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
import torch

from algorithms import registry
from algorithms.train import train
from tests import warm_fork

REPO = Path(__file__).resolve().parents[1]

WILD = textwrap.dedent('''
    import numpy as np
    import torch

    CALLS = []   # (kind, details) of every call, read back by the test


    class Wild:
        """Acts 10x outside the bounds on dimension 0; records what it is given."""
        HYPERPARAMS = {"batch_size": (8, "minibatch size", ">= 1"),
                       "start_steps": (20, "random steps first", ">= 0"),
                       "returns": ("tensor", "what act returns", ("tensor", "array", "list"))}

        def __init__(self, obs_dim, act_dim, action_low, action_high, hp, device):
            CALLS.append(("init", (type(action_low), type(hp), type(device))))
            self.high, self.hp = action_high, hp

        def act(self, obs, explore):
            CALLS.append(("act", (obs.dtype, tuple(obs.shape), explore)))
            action = np.zeros(len(self.high), dtype=np.float32)
            action[0] = 10 * self.high[0]
            kind = self.hp["returns"]
            return torch.as_tensor(action) if kind == "tensor" else \\
                action if kind == "array" else action.tolist()

        def train_step(self, batch, step):
            CALLS.append(("train_step", step))
            return {"loss": torch.tensor(0.0)}

        def state_dict(self):
            return {}

        def load_state_dict(self, state):
            pass
''')


@pytest.fixture
def wild(tmp_path, monkeypatch):
    (tmp_path / "wild_plugin.py").write_text(WILD)
    monkeypatch.syspath_prepend(str(tmp_path))
    sys.modules.pop("wild_plugin", None)
    yield tmp_path
    sys.modules.pop("wild_plugin", None)


@pytest.mark.parametrize("returns", ["tensor", "array", "list"])
def test_act_outside_the_bounds_is_clipped_with_one_warning(wild, capsys, returns):
    cls = registry.agent_class("wild_plugin:Wild")
    hp = registry.resolve("wild_plugin:Wild", {"returns": returns})
    low, high = np.array([-2.0, -1.0], np.float32), np.array([2.0, 1.0], np.float32)
    agent = cls(3, 2, low, high, [0, 1], hp, "cpu")
    capsys.readouterr()
    for _ in range(3):
        action = agent.act(torch.zeros(2, 3), explore=True)
        assert torch.equal(action, torch.tensor([[2.0, 0.0], [2.0, 0.0]]))  # 20 -> 2
    err = capsys.readouterr().err.splitlines()
    assert err == ["warning: plug-in Wild.act returned 20 on action dimension 0 (seed 0), "
                   "outside its bounds [-2, 2]; out-of-bounds actions are clipped to the "
                   "bounds (warned once)"]


def test_types_given_and_when_updates_start(wild, tmp_path, capsys):
    import wild_plugin

    hp = registry.resolve("wild_plugin:Wild", {"steps": 60, "eval_every": 60,
                                                "eval_episodes": 1, "diag_every": 10})
    train("wild_plugin:Wild", "InvertedPendulum-v5", [0], hp, tmp_path / "run", device="cpu",
          progress=False)
    calls = wild_plugin.CALLS
    assert calls[0] == ("init", (np.ndarray, dict, torch.device))
    steps = [c[1] for c in calls if c[0] == "train_step"]
    # one update per environment step once start_steps (20) random steps are done; the
    # first gets step 21, the step whose action the policy chose
    assert steps == list(range(21, 61))
    acts = [c[1] for c in calls if c[0] == "act"]
    assert all(dtype == torch.float32 and shape == (4,) for dtype, shape, _ in acts)
    assert sum(explore for *_, explore in acts) == 40  # training steps 21..60
    assert any(not explore for *_, explore in acts)    # evaluation
    assert capsys.readouterr().err.count("warning: plug-in Wild.act returned") == 1


def test_a_run_through_the_cli_warns_once_and_succeeds(wild, tmp_path):
    result = warm_fork.run(
        [sys.executable, "-m", "algorithms.train", "--algo", "wild_plugin:Wild", "--task",
         "InvertedPendulum-v5", "--steps", "80", "--set", "eval_every=40", "eval_episodes=2",
         "--out", str(tmp_path / "cli")], timeout=300,
        env={**os.environ, "PYTHONPATH": f"{wild}:{REPO}"}, cwd=REPO)
    assert result.returncode == 0, result.stderr
    warnings = [x for x in result.stderr.splitlines() if x.startswith("warning:")]
    assert len(warnings) == 1 and "outside its bounds [-3, 3]" in warnings[0]
