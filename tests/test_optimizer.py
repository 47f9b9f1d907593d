"""algorithms.nets.adam: the fused Adam's direct path equals torch's own Adam(fused=True) step for
step, from the first step on and across a state_dict round trip, and a training process's
optimizers never load torch._dynamo (its import is about 2 s of a process's start)."""
import copy
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from algorithms import nets

ROOT = Path(__file__).resolve().parents[1]
pytestmark = pytest.mark.skipif(not hasattr(torch, "_fused_adam_"), reason="no fused Adam")


def params(seed):
    g = torch.Generator().manual_seed(seed)
    return [torch.randn(3, 4, generator=g).requires_grad_(), torch.randn(4, generator=g)
            .requires_grad_()]


def loss(ps, step):
    return sum(((p * (step + 1)).sin() ** 2).sum() for p in ps)


def train(opt, ps, steps, start=0):
    for t in range(start, start + steps):
        opt.zero_grad()
        loss(ps, t).backward()
        opt.step()


def test_the_direct_path_equals_torchs_fused_step_from_the_first_step():
    ours, theirs = params(0), params(0)
    opt = nets.adam(ours, 1e-2)
    assert isinstance(opt, nets.FusedAdam)
    ref = torch.optim.Adam(theirs, lr=1e-2, fused=True)
    train(opt, ours, 5)
    train(ref, theirs, 5)
    assert opt._lists is not None  # the direct path ran
    for a, b in zip(ours, theirs):
        assert torch.equal(a, b)
    for p, q in zip(ours, theirs):
        for key in ("step", "exp_avg", "exp_avg_sq"):
            s, r = opt.state[p][key], ref.state[q][key]
            assert s.dtype == r.dtype and s.device == r.device and torch.equal(s, r), key
    assert list(opt.state[ours[0]]) == list(ref.state[theirs[0]])  # the state_dict's key order

    # a loaded state (a resumed run) goes on as the uninterrupted one
    resumed = [p.detach().clone().requires_grad_() for p in ours]
    opt2 = nets.adam(resumed, 1e-2)
    opt2.load_state_dict(copy.deepcopy(opt.state_dict()))  # as a checkpoint holds it
    train(opt, ours, 3, start=5)
    train(opt2, resumed, 3, start=5)
    for a, b in zip(ours, resumed):
        assert torch.equal(a, b)


def test_a_parameter_without_gradient_takes_torchs_step():
    ps = params(1)
    opt = nets.adam(ps, 1e-2)
    opt.zero_grad()
    (ps[0] ** 2).sum().backward()  # ps[1] has no gradient: torch's own step, ps[1] untouched
    before = ps[1].detach().clone()
    opt.step()
    assert torch.equal(ps[1], before) and not opt.state[ps[1]]


def test_a_training_process_never_loads_torch_dynamo(tmp_path):
    code = (
        "import sys\n"
        "from algorithms.cli import main\n"
        f"main(['--algo', 'sac', '--task', 'ToyEnv', '--seed', '0', '--steps', '120', '--out', "
        f"{str(tmp_path)!r}, '--set', 'hidden=8', 'batch_size=8', 'start_steps=50', "
        "'eval_every=60', 'eval_episodes=1', 'checkpoint_every=60'])\n"
        "assert 'torch._dynamo' not in sys.modules, 'torch._dynamo was loaded'\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    assert (tmp_path / "seed0" / "eval.csv").is_file()
