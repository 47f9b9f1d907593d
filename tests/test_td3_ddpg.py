"""TD3 and DDPG math on hand-checked cases, the member axis, the networks."""
import copy

import torch

from algorithms import nets
from tests.helpers import (assert_batched_equals_separate, assert_members_independent,
                           make_agent, random_batch)


def test_linear_is_per_member_affine_map():
    layer = nets.Linear(2, 3, 1)
    with torch.no_grad():
        layer.weight.copy_(torch.tensor([[[1.0], [2.0], [3.0]], [[-1.0], [0.0], [1.0]]]))
        layer.bias.copy_(torch.tensor([[[0.5]], [[-0.5]]]))
    x = torch.tensor([[[1.0, 1.0, 1.0]], [[2.0, 0.0, 4.0]]])
    # member 0: 1 + 2 + 3 + 0.5 = 6.5; member 1: -2 + 0 + 4 - 0.5 = 1.5
    assert torch.allclose(layer(x), torch.tensor([[[6.5]], [[1.5]]]))


def test_soft_update_moves_target_by_tau():
    source, target = nets.Linear(1, 2, 2), nets.Linear(1, 2, 2)
    with torch.no_grad():
        for p in source.parameters():
            p.fill_(1.0)
        for p in target.parameters():
            p.fill_(0.0)
    nets.soft_update(target, source, 0.005)
    for p in target.parameters():
        assert torch.allclose(p, torch.full_like(p, 0.005))
    nets.soft_update(target, source, 0.005)  # 0.005 + 0.005 * (1 - 0.005) = 0.009975
    for p in target.parameters():
        assert torch.allclose(p, torch.full_like(p, 0.009975))


def _adam_pair(seed=0):
    """Two copies of one small net, one under nets.adam, one under torch.optim.Adam(fused)."""
    torch.manual_seed(seed)
    net = nets.MLP(2, [3, 4, 1])
    twin = nets.MLP(2, [3, 4, 1])
    twin.load_state_dict(net.state_dict())
    return (net, nets.adam(net.parameters(), 1e-2),
            twin, torch.optim.Adam(twin.parameters(), lr=1e-2, fused=True))


def _adam_step(net, opt, x, skip_last=False):
    opt.zero_grad(set_to_none=True)
    out = net(x)
    out.square().sum().backward()
    if skip_last:  # a parameter without a gradient this step: Adam leaves it and its state alone
        net.last.bias.grad = None
    opt.step()


def test_adam_direct_fused_step_is_torchs_fused_adam_bit_for_bit():
    net, opt, twin, ref = _adam_pair()
    assert isinstance(opt, nets.FusedAdam)
    x = torch.randn(2, 5, 3)
    for i in range(6):  # the first step builds the state; the later ones take the direct call
        _adam_step(net, opt, x * (i + 1), skip_last=(i == 3))
        _adam_step(twin, ref, x * (i + 1), skip_last=(i == 3))
        for p, q in zip(net.parameters(), twin.parameters()):
            assert torch.equal(p, q)
    assert opt._lists is not None  # the direct path was in use
    assert opt.state[net.last.bias]["step"].item() == 5  # skipped once
    assert torch.equal(opt.state[net.last.weight]["step"], ref.state[twin.last.weight]["step"])
    assert net.last.weight.grad is not None
    opt.zero_grad()
    assert all(p.grad is None for p in net.parameters())


def test_adam_direct_path_after_load_state_dict_uses_the_loaded_moments():
    net, opt, twin, ref = _adam_pair(1)
    x = torch.randn(2, 5, 3)
    for model, optimiser in ((net, opt), (twin, ref)):  # the same story under both
        for _ in range(3):
            _adam_step(model, optimiser, x)
        saved = copy.deepcopy((model.state_dict(), optimiser.state_dict()))
        _adam_step(model, optimiser, 2 * x)  # moves away from the saved state ...
        model.load_state_dict(saved[0])
        optimiser.load_state_dict(saved[1])  # ... and comes back to it
        for _ in range(3):
            _adam_step(model, optimiser, x)
    for p, q in zip(net.parameters(), twin.parameters()):
        assert torch.equal(p, q)


def test_member_init_depends_only_on_own_seed():
    a = make_agent("td3", [3, 7])
    b = make_agent("td3", [7])
    assert torch.equal(a.actor.net.layers[0].weight[1], b.actor.net.layers[0].weight[0])
    assert not torch.equal(a.actor.net.layers[0].weight[0], a.actor.net.layers[0].weight[1])


def test_td3_target_clips_noise_and_takes_min_of_twin_critics():
    agent = make_agent("td3", [0], obs_dim=1, act_dim=2, low=-2.0, high=2.0)  # max_action 2
    agent.actor_target = lambda s: torch.full((*s.shape[:2], 2), 1.5)
    # Q1' = sum(a), Q2' = 3 - sum(a): min picks the smaller one
    agent.critic_target = lambda s, a: [a.sum(-1, keepdim=True), 3 - a.sum(-1, keepdim=True)]
    agent.randn = lambda *shape: torch.full((1, *shape), 10.0)  # clipped to c = 0.5
    batch = {"next_obs": torch.zeros(1, 1, 1), "rew": torch.tensor([[[1.0]]]),
             "not_done": torch.tensor([[[1.0]]])}
    # noise = clip(10 * 0.2, -0.5, 0.5) * max_action = 1.0; a' = clip(1.5 + 1.0, -2, 2) = 2 per dim
    # Q1' = 4, Q2' = -1 -> min -1; y = 1 + 0.99 * 1 * (-1) = 0.01
    assert torch.allclose(agent.target_q(batch), torch.tensor([[[0.01]]]), atol=1e-6)
    batch["not_done"] = torch.tensor([[[0.0]]])  # a real termination: no bootstrap
    assert torch.allclose(agent.target_q(batch), torch.tensor([[[1.0]]]))


def test_td3_actor_and_targets_wait_for_policy_delay():
    agent = make_agent("td3", [0], policy_freq=2)
    actor0 = [p.clone() for p in agent.actor.parameters()]
    critic_target0 = [p.clone() for p in agent.critic_target.parameters()]
    batch = random_batch(1, 8, agent.obs_dim, agent.act_dim)
    first = agent.update(batch, step=1)
    assert "actor_loss" not in first
    assert all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters()))
    assert all(torch.equal(a, b) for a, b in zip(critic_target0, agent.critic_target.parameters()))
    second = agent.update(batch, step=2)
    assert "actor_loss" in second
    assert not all(torch.equal(a, b) for a, b in zip(actor0, agent.actor.parameters()))
    assert not all(torch.equal(a, b) for a, b in zip(critic_target0, agent.critic_target.parameters()))


def test_td3_actor_loss_is_minus_q1():
    agent = make_agent("td3", [0])
    batch = random_batch(1, 8, agent.obs_dim, agent.act_dim)
    loss, _ = agent.actor_loss(batch)
    obs = batch["obs"]
    q1 = agent.critic(obs, agent.actor(obs))[0]
    assert torch.allclose(loss, -q1.mean().reshape(1))


def test_ddpg_has_one_critic_and_updates_actor_every_step():
    agent = make_agent("ddpg", [0])
    assert len(agent.critic.heads) == 1
    batch = random_batch(1, 8, agent.obs_dim, agent.act_dim)
    assert "actor_loss" in agent.update(batch, step=1)
    assert "actor_loss" in agent.update(batch, step=2)


def test_exploration_stays_in_bounds():
    agent = make_agent("td3", [0, 1], low=-0.5, high=0.5, expl_noise=5.0)
    a = agent.act(torch.randn(2, agent.obs_dim), explore=True)
    assert a.shape == (2, agent.act_dim) and a.abs().max() <= 0.5


def test_td3_members_independent():
    assert_members_independent("td3")


def test_ddpg_members_independent():
    assert_members_independent("ddpg")


def test_td3_batched_equals_separate():
    assert_batched_equals_separate("td3", policy_freq=2)


def test_ddpg_batched_equals_separate():
    assert_batched_equals_separate("ddpg")
