"""TD3 with layer-normalised critics ("TD3-LN"), a single-seed plug-in in plain PyTorch, the
sfujim/TD3 way: networks, then the update. Not one of the paper's eight: LayerNorm in the critic
is a common, cheap stabiliser of off-policy value learning.

    python -m algorithms.train --algo examples.td3_layernorm:TD3LayerNorm --task Hopper-v5 \\
        --seed 0 1 --steps 6000 --set start_steps=1000 eval_every=2000 --out /tmp/ln

(from the repository root; elsewhere put this file's folder on PYTHONPATH). docs/own_algorithm.md
explains the contract this class follows.
"""
import copy

import torch
import torch.nn.functional as F
from torch import nn


class Actor(nn.Module):
    def __init__(self, obs_dim, act_dim, hidden, scale, bias):
        super().__init__()
        self.net = nn.Sequential(nn.Linear(obs_dim, hidden), nn.ReLU(),
                                 nn.Linear(hidden, hidden), nn.ReLU(), nn.Linear(hidden, act_dim))
        self.register_buffer("scale", scale)
        self.register_buffer("bias", bias)

    def forward(self, obs):
        return self.scale * torch.tanh(self.net(obs)) + self.bias


def critic(obs_dim, act_dim, hidden):
    return nn.Sequential(nn.Linear(obs_dim + act_dim, hidden), nn.LayerNorm(hidden), nn.ReLU(),
                         nn.Linear(hidden, hidden), nn.LayerNorm(hidden), nn.ReLU(),
                         nn.Linear(hidden, 1))


class TD3LayerNorm:
    DISPLAY_NAME = "TD3-LN"
    HYPERPARAMS = {
        "hidden": (256, "width of the two hidden layers of actor and critics", ">= 1"),
        "lr": (3e-4, "Adam learning rate of actor and critics", "> 0"),
        "tau": (5e-3, "target update rate", "(0, 1]"),
        "gamma": (0.99, "discount factor", "[0, 1)"),
        "batch_size": (256, "minibatch size", ">= 1"),
        "start_steps": (25_000, "uniform random actions before the policy acts", ">= 0"),
        "policy_freq": (2, "actor and targets every this many critic steps", ">= 1"),
        "policy_noise": (0.2, "target smoothing noise, times max_action", ">= 0"),
        "noise_clip": (0.5, "clip of the smoothing noise, times max_action", ">= 0"),
        "expl_noise": (0.1, "exploration noise std, times max_action", ">= 0"),
    }

    def __init__(self, obs_dim, act_dim, action_low, action_high, hp, device):
        self.hp, self.device = hp, device
        low = torch.as_tensor(action_low, dtype=torch.float32, device=device)
        high = torch.as_tensor(action_high, dtype=torch.float32, device=device)
        self.low, self.high, self.scale = low, high, (high - low) / 2
        self.actor = Actor(obs_dim, act_dim, hp["hidden"], self.scale, (high + low) / 2).to(device)
        self.q1 = critic(obs_dim, act_dim, hp["hidden"]).to(device)
        self.q2 = critic(obs_dim, act_dim, hp["hidden"]).to(device)
        self.actor_target = copy.deepcopy(self.actor)
        self.q1_target, self.q2_target = copy.deepcopy(self.q1), copy.deepcopy(self.q2)
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=hp["lr"])
        self.critic_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()],
                                           lr=hp["lr"])
        self.updates = 0

    @torch.no_grad()
    def act(self, obs, explore):
        action = self.actor(obs)
        if explore:
            action = action + torch.randn_like(action) * self.hp["expl_noise"] * self.scale
        return torch.clamp(action, self.low, self.high)

    @torch.no_grad()
    def value(self, obs):
        return self.q1(torch.cat([obs, self.actor(obs)], dim=-1))[:, 0]

    def train_step(self, batch, step):
        hp = self.hp
        self.updates += 1
        obs, act, rew = batch["obs"], batch["act"], batch["rew"]
        with torch.no_grad():
            noise = (torch.randn_like(act) * hp["policy_noise"]).clamp(-hp["noise_clip"],
                                                                        hp["noise_clip"])
            next_act = torch.clamp(self.actor_target(batch["next_obs"]) + noise * self.scale,
                                   self.low, self.high)
            next_sa = torch.cat([batch["next_obs"], next_act], dim=-1)
            target_q = torch.min(self.q1_target(next_sa), self.q2_target(next_sa))
            y = rew + hp["gamma"] * batch["not_done"] * target_q
        sa = torch.cat([obs, act], dim=-1)
        critic_loss = F.mse_loss(self.q1(sa), y) + F.mse_loss(self.q2(sa), y)
        self.critic_opt.zero_grad()
        critic_loss.backward()
        self.critic_opt.step()
        out = {"critic_loss": critic_loss.detach()}
        if self.updates % hp["policy_freq"] == 0:
            actor_loss = -self.q1(torch.cat([obs, self.actor(obs)], dim=-1)).mean()
            self.actor_opt.zero_grad()
            actor_loss.backward()
            self.actor_opt.step()
            with torch.no_grad():
                for net, target in ((self.actor, self.actor_target), (self.q1, self.q1_target),
                                    (self.q2, self.q2_target)):
                    for p, tp in zip(net.parameters(), target.parameters()):
                        tp.mul_(1 - hp["tau"]).add_(hp["tau"] * p)
            out["actor_loss"] = actor_loss.detach()
        return out

    def state_dict(self):
        nets = ("actor", "q1", "q2", "actor_target", "q1_target", "q2_target", "actor_opt",
                "critic_opt")
        return {**{n: getattr(self, n).state_dict() for n in nets}, "updates": self.updates}

    def load_state_dict(self, state):
        for name, value in state.items():
            if name == "updates":
                self.updates = value
            else:
                getattr(self, name).load_state_dict(value)
