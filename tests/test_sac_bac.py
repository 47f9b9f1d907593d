"""SAC and BAC math on hand-checked cases, the member axis, and short real runs."""
import csv
import json
import math

import pytest
import torch
from torch import distributions as D
from torch import nn

from algorithms import nets, registry
from algorithms.bac import expectile_loss, expectile_weight
from algorithms.sac import GaussianActor, squashed_log_prob, tanh_log_det
from algorithms.train import train
from tests.helpers import (assert_batched_equals_separate, assert_members_independent,
                           make_agent, random_batch, small_hp)


# --- SAC: the tanh-Gaussian log-probability -------------------------------------------------

def test_tanh_log_prob_hand_case():
    # 1-D, mean 0, std 1, u = 0.5:
    #   log N(0.5; 0, 1)  = -0.5 * 0.25 - 0.5 * log(2 pi) = -0.125 - 0.918939 = -1.043939
    #   tanh(0.5) = 0.462117, 1 - tanh^2 = 0.786448, log(0.786448) = -0.240229
    #   log pi(a) = -1.043939 - (-0.240229) = -0.803710
    # with action scale 2 ([-2, 2]): -0.803710 - log 2 = -0.803710 - 0.693147 = -1.496857
    u, mean, log_std = torch.tensor([0.5]), torch.tensor([0.0]), torch.tensor([0.0])
    unit = squashed_log_prob(u, mean, log_std, torch.tensor([1.0])).item()
    double = squashed_log_prob(u, mean, log_std, torch.tensor([2.0])).item()
    assert unit == pytest.approx(-0.803710, abs=1e-5)
    assert double == pytest.approx(-1.496857, abs=1e-5)


def test_tanh_log_det_is_stable_where_the_naive_form_is_not():
    u = torch.tensor([-30.0, -3.0, 0.0, 0.7, 30.0], dtype=torch.float64)
    stable = tanh_log_det(u)
    assert torch.isfinite(stable).all()
    torch.testing.assert_close(stable[1:4], torch.log(1 - torch.tanh(u[1:4]) ** 2))
    assert math.isinf(torch.log(1 - torch.tanh(torch.tensor(30.0)) ** 2).item())  # naive: -inf
    assert stable[-1].item() == pytest.approx(2 * (math.log(2) - 30), abs=1e-9)


def reference_log_prob(mean, std, scale, bias, action):
    """torch.distributions: N(mean, std) pushed through tanh, then x -> scale * x + bias."""
    squashed = D.TransformedDistribution(D.Normal(mean, std),
                                         [D.TanhTransform(), D.AffineTransform(bias, scale)])
    return D.Independent(squashed, 1).log_prob(action)[..., None]


def test_tanh_log_prob_matches_torch_distributions():
    g = torch.Generator().manual_seed(0)
    mean = torch.randn(4, 5, 3, generator=g, dtype=torch.float64)
    log_std = torch.rand(4, 5, 3, generator=g, dtype=torch.float64) * 2 - 1.5
    u = mean + log_std.exp() * torch.randn(4, 5, 3, generator=g, dtype=torch.float64)
    scale = torch.tensor([1.0, 2.0, 0.5], dtype=torch.float64)
    bias = torch.tensor([0.0, 1.0, -0.5], dtype=torch.float64)
    action = scale * torch.tanh(u) + bias
    torch.testing.assert_close(squashed_log_prob(u, mean, log_std, scale),
                               reference_log_prob(mean, log_std.exp(), scale, bias, action))


def test_actor_sample_matches_torch_distributions():
    # seeded: the reference inverts the float32 action (atanh), which loses digits where tanh
    # saturates: 3 of 3000 seeds fell outside the tolerance, as the unseeded global generator did
    # once after the other tests in one process (the float64 test above checks the formula)
    torch.manual_seed(0)
    scale, bias = torch.tensor([1.0, 2.0, 0.5]), torch.tensor([0.0, 1.0, -0.5])
    actor = GaussianActor(nets.MLP(2, [4, 8, 8, 6]), 3, scale, bias)
    obs, noise = torch.randn(2, 7, 4), torch.randn(2, 7, 3)
    action, log_pi = actor.sample(obs, noise)
    mean, log_std = actor(obs)
    assert log_pi.shape == (2, 7, 1)
    assert ((action - bias).abs() <= scale).all()
    torch.testing.assert_close(log_pi, reference_log_prob(mean, log_std.exp(), scale, bias, action),
                               atol=1e-4, rtol=1e-4)
    torch.testing.assert_close(actor.deterministic(obs), scale * torch.tanh(mean) + bias)


def test_actor_clamps_log_std():
    actor = GaussianActor(nets.MLP(1, [2, 4, 4, 2]), 1, torch.ones(1), torch.zeros(1))
    with torch.no_grad():
        actor.net.last.bias[0, 0, 1] = 50.0   # log_std head far above 2
    assert actor(torch.zeros(1, 3, 2))[1].max().item() == 2.0
    with torch.no_grad():
        actor.net.last.bias[0, 0, 1] = -50.0  # far below -20
    assert actor(torch.zeros(1, 3, 2))[1].min().item() == -20.0


# --- SAC: temperature, critic target, acting ------------------------------------------------

def test_temperature_loss_and_gradient_sign():
    agent = make_agent("sac", [0, 1], act_dim=2)      # target entropy -2
    assert agent.target_entropy == -2.0
    with torch.no_grad():
        agent.temperature.log_alpha.fill_(math.log(0.5))
    # member 0: log pi = 3, entropy -3 below the target -2; member 1: log pi = -5, entropy 5 above
    log_pi = torch.tensor([3.0, -5.0])[:, None, None].expand(2, 8, 1)
    loss = agent.temperature_loss(log_pi)
    # -log(0.5) * (3 - 2) = 0.693147; -log(0.5) * (-5 - 2) = -4.852030
    torch.testing.assert_close(loss, torch.tensor([0.693147, -4.852030]))
    loss.sum().backward()
    grad = agent.temperature.log_alpha.grad  # d/dlog_alpha = -(log pi + target): -1 and 7
    torch.testing.assert_close(grad, torch.tensor([-1.0, 7.0]))
    before = agent.temperature().detach().clone()
    agent.temperature.log_alpha.grad = None
    agent.temperature_step(log_pi)
    after = agent.temperature().detach()
    assert after[0] > before[0]  # entropy below target: alpha rises
    assert after[1] < before[1]  # entropy above target: alpha falls


def substitute_targets(agent, batch_size=1):
    """a' = 0.5 per dim, log pi(a'|s') = -1; Q1' = sum(a') = 1, Q2' = 3 - sum(a') = 2; alpha 0.5."""
    agent.sample = lambda s: (torch.full((1, s.shape[1], 2), 0.5),
                              torch.full((1, s.shape[1], 1), -1.0))
    agent.critic_target = lambda s, a: [a.sum(-1, keepdim=True), 3 - a.sum(-1, keepdim=True)]
    with torch.no_grad():
        agent.temperature.log_alpha.fill_(math.log(0.5))
    return {"next_obs": torch.zeros(1, batch_size, 1), "rew": torch.tensor([[[1.0]]]),
            "not_done": torch.tensor([[[1.0]]])}


def test_sac_critic_target_hand_case():
    agent = make_agent("sac", [0], obs_dim=1, act_dim=2)
    batch = substitute_targets(agent)
    # min(Q1', Q2') = min(1, 2) = 1; soft value 1 - 0.5 * (-1) = 1.5; y = 1 + 0.99 * 1.5 = 2.485
    torch.testing.assert_close(agent.target_q(batch), torch.tensor([[[2.485]]]))
    batch["not_done"] = torch.tensor([[[0.0]]])  # a real termination: no bootstrap
    torch.testing.assert_close(agent.target_q(batch), torch.tensor([[[1.0]]]))


def test_sac_actor_loss_uses_alpha_log_pi_minus_min_q():
    agent = make_agent("sac", [0], obs_dim=1, act_dim=2)
    agent.sample = lambda s: (torch.full((1, s.shape[1], 2), 0.5, requires_grad=True),
                              torch.full((1, s.shape[1], 1), -1.0))
    agent.critic = lambda s, a: [a.sum(-1, keepdim=True), 3 - a.sum(-1, keepdim=True)]
    with torch.no_grad():
        agent.temperature.log_alpha.fill_(math.log(0.5))
    diagnostics = agent.actor_step({"obs": torch.zeros(1, 4, 1)}, step=0)
    # 0.5 * (-1) - min(1, 2) = -1.5; entropy = -log pi = 1
    torch.testing.assert_close(diagnostics["actor_loss"], torch.tensor([-1.5]))
    torch.testing.assert_close(diagnostics["entropy"], torch.tensor([1.0]))
    # the temperature step follows on the same log pi, in the same dict (TD3's hook signature):
    # -log(0.5) * (-1 + target_entropy) = 0.693 * (-1 - 2); entropy 1 is above the target -2,
    # so alpha falls below 0.5
    expected = -math.log(0.5) * (-1.0 + agent.target_entropy)
    torch.testing.assert_close(diagnostics["alpha_loss"], torch.tensor([expected]))
    assert agent.target_entropy == -2 and diagnostics["alpha"].item() < 0.5


@pytest.mark.parametrize("algo", ["sac", "bac"])
def test_evaluation_is_deterministic_and_exploration_is_not(algo):
    agent = make_agent(algo, [0, 1], low=-0.5, high=0.5)
    obs = torch.randn(2, agent.obs_dim)
    first, second = agent.act(obs), agent.act(obs)
    assert torch.equal(first, second)
    torch.testing.assert_close(first, agent.actor.deterministic(obs[:, None])[:, 0])
    explore = [agent.act(obs, explore=True) for _ in range(2)]
    assert not torch.equal(explore[0], explore[1]) and not torch.equal(explore[0], first)
    assert all(a.shape == (2, agent.act_dim) and a.abs().max() <= 0.5 for a in explore)


# --- BAC: the expectile value and the BEE target --------------------------------------------

def test_expectile_weights_hand_case():
    diff = torch.tensor([2.0, -1.0, 0.0, -0.5])[None, :, None]
    # positive (and zero) -> tau = 0.7, negative -> 1 - tau = 0.3
    torch.testing.assert_close(expectile_weight(diff, 0.7)[0, :, 0],
                               torch.tensor([0.7, 0.3, 0.7, 0.3]))
    # (0.7 * 4 + 0.3 * 1 + 0.7 * 0 + 0.3 * 0.25) / 4 = 3.175 / 4 = 0.79375
    torch.testing.assert_close(expectile_loss(diff, 0.7), torch.tensor([0.79375]))
    # tau = 0.5 is half the squared error: (4 + 1 + 0 + 0.25) / 2 / 4 = 0.65625
    torch.testing.assert_close(expectile_loss(diff, 0.5), torch.tensor([0.65625]))


def test_bac_bee_target_mixes_exploitation_and_exploration():
    agent = make_agent("bac", [0], obs_dim=1, act_dim=2)
    batch = substitute_targets(agent)
    agent.value = lambda s: torch.full((1, s.shape[1], 1), 3.0)
    # y_explore = SAC's 2.485 (above); y_exploit = 1 + 0.99 * V(s') = 1 + 0.99 * 3 = 3.97
    for lam, expected in [(1.0, 3.97), (0.0, 2.485), (0.5, (3.97 + 2.485) / 2)]:
        agent.hp["bee_lambda"] = lam
        torch.testing.assert_close(agent.target_q(batch), torch.tensor([[[expected]]]))
    torch.testing.assert_close(agent.target_diagnostics["target_exploit"], torch.tensor([3.97]))
    batch["not_done"] = torch.tensor([[[0.0]]])
    torch.testing.assert_close(agent.target_q(batch), torch.tensor([[[1.0]]]))


class ConstantValue(nn.Module):
    def __init__(self, value):
        super().__init__()
        self.v = nn.Parameter(torch.tensor([[[value]]]))

    def forward(self, obs):
        return self.v.expand(obs.shape[0], obs.shape[1], 1)


@pytest.mark.parametrize("value_entropy, v, expected, rises", [
    # error d = min(Q1', Q2')(s, a_buffer) - (V - alpha log pi) = 2 - (V + 0.5)
    (True, 1.0, 0.175, True),    # d = 0.5 >= 0: weight 0.7 * 0.25 = 0.175, V rises
    (True, 3.0, 0.675, False),   # d = -1.5 < 0: weight 0.3 * 2.25 = 0.675, V falls
    (False, 1.0, 0.7, True),     # without the entropy term d = 2 - 1 = 1: 0.7 * 1 = 0.7
])
def test_bac_value_regresses_on_target_critics_at_buffer_actions(value_entropy, v, expected, rises):
    agent = make_agent("bac", [0], obs_dim=1, act_dim=2, value_entropy=value_entropy)
    substitute_targets(agent)
    seen = []
    agent.critic_target = lambda s, a: seen.append(a) or [torch.full_like(a[..., :1], 2.0),
                                                         torch.full_like(a[..., :1], 4.0)]
    agent.value = ConstantValue(v)
    agent.value_opt = nets.adam(agent.value.parameters(), 0.1)
    batch = {"obs": torch.zeros(1, 4, 1), "act": torch.full((1, 4, 2), 0.25)}
    diagnostics = agent.value_step(batch)
    assert torch.equal(seen[0], batch["act"])  # the buffer's actions, not the policy's
    torch.testing.assert_close(diagnostics["value_loss"], torch.tensor([expected]))
    assert (agent.value.v.item() > v) == rises  # V moves towards its target


def test_bac_value_has_no_target_network_and_targets_update_every_interval():
    agent = make_agent("bac", [0])
    assert not hasattr(agent, "value_target")
    assert agent.hp["target_update_interval"] == 2
    target0 = [p.clone() for p in agent.critic_target.parameters()]
    batch = random_batch(1, 8, agent.obs_dim, agent.act_dim)
    agent.update(batch, step=1)
    assert all(torch.equal(a, b) for a, b in zip(target0, agent.critic_target.parameters()))
    agent.update(batch, step=2)
    assert not all(torch.equal(a, b) for a, b in zip(target0, agent.critic_target.parameters()))


def test_bac_arch_bac_has_layernorm_tanh_elu_body():
    agent = make_agent("bac", [0])
    body = agent.critic.heads[0]
    assert hasattr(body, "norm") and len(body.layers) == 3
    assert make_agent("bac", [0], arch="sac").critic.heads[0].__class__ is nets.MLP


def test_registry_defaults_follow_the_papers():
    sac, bac = registry.resolve("sac", {}), registry.resolve("bac", {})
    for hp in (sac, bac):
        assert (hp["actor_lr"], hp["critic_lr"], hp["alpha_lr"]) == (3e-4, 3e-4, 3e-4)
        assert (hp["tau"], hp["gamma"], hp["n_critics"]) == (5e-3, 0.99, 2)
        assert hp["start_steps"] == 10_000
        assert (hp["policy_freq"], hp["target_entropy_scale"], hp["init_alpha"]) == (1, 1.0, 1.0)
    assert (sac["hidden"], sac["batch_size"], sac["target_update_interval"]) == (256, 256, 1)
    assert (bac["hidden"], bac["batch_size"], bac["target_update_interval"]) == (512, 512, 2)
    assert (bac["bee_lambda"], bac["expectile"], bac["value_lr"]) == (0.5, 0.7, 3e-4)
    assert bac["value_entropy"] is True and bac["arch"] == "bac"
    with pytest.raises(registry.ConfigError):
        registry.resolve("bac", {"arch": "resnet"})


# --- the member axis ------------------------------------------------------------------------

@pytest.mark.parametrize("algo, overrides", [("sac", {}), ("bac", {}), ("bac", {"arch": "sac"})])
def test_members_independent(algo, overrides):
    assert_members_independent(algo, **overrides)


@pytest.mark.parametrize("algo, overrides", [("sac", {}), ("bac", {}),
                                             ("bac", {"arch": "sac", "value_entropy": False})])
def test_batched_equals_separate(algo, overrides):
    # a large alpha_lr lets the members' temperatures part within 4 updates, so a temperature
    # shared across members (e.g. a mean over the member axis) would fail here
    assert_batched_equals_separate(algo, alpha_lr=0.1, **overrides)


def test_member_init_depends_only_on_own_seed():
    a, b = make_agent("bac", [3, 7]), make_agent("bac", [7])
    assert torch.equal(a.value.layers[0].weight[1], b.value.layers[0].weight[0])
    assert not torch.equal(a.value.layers[0].weight[0], a.value.layers[0].weight[1])


# --- short real runs ------------------------------------------------------------------------

@pytest.mark.parametrize("algo", ["sac", "bac"])
def test_short_real_run_writes_all_three_files(tmp_path, algo):
    hp = small_hp(algo, hidden=32, batch_size=32, steps=300, start_steps=100, eval_every=100,
                  eval_episodes=2, diag_every=50)
    folder = train(algo, "InvertedPendulum-v5", [0], hp, tmp_path, progress=False)[0]
    with open(folder / "eval.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [0, 100, 200, 300]
    assert all(len(r["returns"].split(";")) == 2 for r in rows)
    with open(folder / "diagnostics.csv") as f:
        diag = list(csv.DictReader(f))
    assert [int(r["step"]) for r in diag] == [150, 200, 250, 300]  # updates start after 100
    expected = {"critic_loss", "actor_loss", "q_mean", "alpha", "alpha_loss", "entropy"}
    if algo == "bac":
        expected |= {"value_loss", "v_mean", "target_exploit", "target_explore"}
    assert expected <= set(diag[0])
    assert all(math.isfinite(float(r["critic_loss"])) for r in diag)
    record = json.loads((folder / "run.json").read_text())
    assert record["status"] == "finished" and record["steps_done"] == 300
    assert record["hyperparams"]["hidden"] == 32 and record["hyperparams"]["batch_size"] == 32
