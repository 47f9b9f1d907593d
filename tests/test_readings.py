"""The readings the paper leaves open, as switches (docs/sac_bac.md, docs/choices.md): SAC's and
BAC's log-probability scale term, when updates start, DDPG's target smoothing; and an older run
stays the same configuration when a switch is added with its old behaviour as the default."""
import json
import math

import pytest
import torch

from algorithms import registry
from algorithms.sac import squashed_log_prob
from algorithms.train import config_difference, run_config, train
from tests.helpers import make_agent, random_batch


def test_the_scale_term_is_exactly_minus_sum_log_scale():
    u = torch.tensor([[0.3, -1.2]])
    mean, log_std = torch.tensor([[0.1, -1.0]]), torch.tensor([[-0.5, 0.2]])
    scale = torch.tensor([0.4, 3.0])
    # closed form: log N(u; mean, std) - log(1 - tanh(u)^2) [- log scale], summed over dims
    normal = torch.distributions.Normal(mean, log_std.exp()).log_prob(u)
    squash = torch.log(1 - torch.tanh(u) ** 2)
    with_term = (normal - squash - torch.log(scale)).sum()
    without = (normal - squash).sum()
    torch.testing.assert_close(squashed_log_prob(u, mean, log_std, scale)[0, 0], with_term)
    torch.testing.assert_close(squashed_log_prob(u, mean, log_std, scale, False)[0, 0], without)
    # Humanoid's bounds: +-0.4 on 17 dims shift log pi by -17 log 0.4 = 15.58 nats
    assert -17 * math.log(0.4) == pytest.approx(15.58, abs=0.01)


@pytest.mark.parametrize("algo", ["sac", "bac"])
def test_the_switch_reaches_the_actor(algo):
    on = make_agent(algo, [0], low=-0.4, high=0.4)
    off = make_agent(algo, [0], low=-0.4, high=0.4, log_prob_scale_term=False)
    assert on.actor.scale_term and not off.actor.scale_term
    obs, noise = torch.randn(1, 5, on.obs_dim), torch.randn(1, 5, on.act_dim)
    off.actor.load_state_dict(on.actor.state_dict())
    _, lp_on = on.actor.sample(obs, noise)
    _, lp_off = off.actor.sample(obs, noise)
    # without the term: log pi = (with it) + sum log(scale) = (with it) + |A| log 0.4
    torch.testing.assert_close(lp_off - lp_on, torch.full_like(lp_on, on.act_dim * math.log(0.4)))


def test_ddpg_without_target_smoothing_is_ourddpg():
    agent = make_agent("ddpg", [0], policy_noise=0.0)
    batch = random_batch(1, 8, agent.obs_dim, agent.act_dim)
    with torch.no_grad():
        next_q = agent.critic_target(batch["next_obs"], agent.actor_target(batch["next_obs"]))[0]
        expected = batch["rew"] + agent.hp["gamma"] * batch["not_done"] * next_q
    torch.testing.assert_close(agent.target_q(batch), expected)


@pytest.mark.parametrize("start, updates", [("start_steps", 300 - 100), ("batch", 300 - 31)])
def test_when_updates_start(tmp_path, start, updates):
    hp = registry.resolve("sac", {"hidden": "16", "batch_size": "32", "start_steps": "100",
                                  "steps": "300", "eval_every": "300", "eval_episodes": "1",
                                  "diag_every": "50", "update_start": start})
    [folder] = train("sac", "ToyEnv", [0], hp, tmp_path, progress=False)
    record = json.loads((folder / "run.json").read_text())
    assert record["updates"] == updates


def test_a_switch_added_later_with_the_old_behaviour_as_default_changes_nothing():
    hp = registry.resolve("sac", {})
    current = run_config("sac", "ToyEnv", [0], hp)
    older = json.loads(json.dumps(current))
    del older["hyperparams"]["log_prob_scale_term"], older["hyperparams"]["update_start"]
    assert config_difference(older, current) is None
    changed = run_config("sac", "ToyEnv", [0], {**hp, "log_prob_scale_term": False})
    assert "log_prob_scale_term" in config_difference(older, changed)


def test_nnpg_anchor_source_switch_keeps_older_runs_and_refuses_bad_values():
    """NNPG's anchor source (docs/alh_nnpg.md, NNPG choice 4): `executed` is the old behaviour,
    so a run.json from before the switch is the same configuration; ranges are checked."""
    hp = registry.resolve("nnpg", {})
    assert (hp["anchor_source"], hp["anchor_k"], hp["anchor_warmup"]) == ("executed", 10, 4000)
    current = run_config("nnpg", "ToyEnv", [0], hp)
    older = json.loads(json.dumps(current))
    for key in ("anchor_source", "anchor_k", "anchor_warmup"):
        del older["hyperparams"][key]
    assert config_difference(older, current) is None
    sampled = run_config("nnpg", "ToyEnv", [0], {**hp, "anchor_source": "sampled"})
    assert "anchor_source" in config_difference(older, sampled)
    for key, value in (("anchor_source", "faiss"), ("anchor_k", "0"), ("anchor_warmup", "-1")):
        with pytest.raises(registry.ConfigError, match=f"'{key}'"):
            registry.resolve("nnpg", {key: value})
