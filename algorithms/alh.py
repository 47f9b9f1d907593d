"""ALH (Quang & Lauw, "Augmenting Decision with Hypothesis in Reinforcement Learning", ICML 2024)
on TD3, after the authors' nbtpj/ALH code/online/memTD3.py with the adaptive rollout of
code/online/main.py (ALH-a). Every fact taken from that code, and every choice made here, is in
docs/alh_nnpg.md.

Actor and critics see [s, h], h a hypothesis vector (64-d). A memory module over x = [s, a, r]
gives h: an encoder E (two sigmoid hidden layers) whose outputs are L2-normalised and averaged
over a set of transitions, trained every `train_every` updates through a denoising decoder D that
reconstructs x from (noisy x, h), plus a diversity term pushing h away from a learned initial
hypothesis h0. During updates h is the average of E over a random half of the minibatch (no
gradient), one h per row, used for s and s'. During rollouts each step folds into h:
h <- normalize(normalize(E(x)) + h), and h restarts from h0 at every episode start.
"""
import math

import torch
from torch import nn

from algorithms.base import per_member_mean
from algorithms.nets import Linear, adam, init_members_from_seeds
from algorithms.td3 import HYPERPARAMS as TD3_HYPERPARAMS
from algorithms.td3 import TD3

HYPERPARAMS = {
    **TD3_HYPERPARAMS,
    "start_steps": (25_000, "uniform random actions before the policy acts", ">= 0"),
    "policy_freq": (2, "policy update frequency d: actor and targets every d critic steps", ">= 1"),
    "hypothesis_dim": (64, "size of the hypothesis vector h that actor and critics also take",
                       ">= 1"),
    "memory_hidden": (256, "width of the two sigmoid hidden layers of the memory encoder and decoder",
                      ">= 1"),
    "memory_lr": (3e-4, "Adam learning rate of the memory encoder and decoder", "> 0"),
    "h0_lr": (3e-4, "Adam learning rate of the learned initial hypothesis h0", "> 0"),
    "train_every": (10, "memory (encoder, decoder, h0) step every this many updates", ">= 1"),
    "ae_noise": (0.2, "denoising input noise std, times each feature's range over the minibatch",
                 ">= 0"),
    "diversity_weight": (1.0, "weight of the diversity term -(mse(h_1, h0) + mse(h, h0))", ">= 0"),
    "norm_eps": (0.03, "eps of the L2 normalisations: x / max(||x||, eps)", "> 0"),
    "set_size": (0, "transitions averaged into each row's h during updates; 0: batch_size // 2",
                 ">= 0"),
}


def normalize(x, eps):
    """L2 normalisation over the last axis, x / max(||x||, eps) (torch.nn.functional.normalize)."""
    return x / x.norm(dim=-1, keepdim=True).clamp_min(eps)


def uniform_ints(normal, high):
    """Map standard normal draws to integers uniform on {0, ..., high - 1} (through the normal CDF),
    so the agent's integer draws also go through Agent.randn."""
    u = 0.5 * (1.0 + torch.erf(normal / math.sqrt(2.0)))
    return torch.clamp((u * high).long(), 0, high - 1)


class SigmoidMLP(nn.Module):
    """Linear -> sigmoid -> ... -> Linear with the member axis (nbtpj/ALH's encoder and decoder)."""

    def __init__(self, members, sizes):
        super().__init__()
        self.layers = nn.ModuleList(Linear(members, i, o) for i, o in zip(sizes[:-1], sizes[1:]))

    def forward(self, x):
        for layer in self.layers[:-1]:
            x = torch.sigmoid(layer(x))
        return self.layers[-1](x)


class Memory(nn.Module):
    """Encoder E: x -> h-space, decoder D: (x, h) -> x, and the learned initial hypothesis h0 [N, H]."""

    def __init__(self, members, x_dim, hidden, hyp_dim):
        super().__init__()
        self.encoder = SigmoidMLP(members, [x_dim, hidden, hidden, hyp_dim])
        self.decoder = SigmoidMLP(members, [x_dim + hyp_dim, hidden, hidden, x_dim])
        self.h0 = nn.Parameter(torch.zeros(members, hyp_dim))  # nbtpj/ALH: zeros, learned


class ALH(TD3):
    HYPERPARAMS = HYPERPARAMS

    def __init__(self, obs_dim, act_dim, action_low, action_high, seeds, hp, device):
        hyp = hp["hypothesis_dim"]
        # TD3's actor and critics, built on [s, h] instead of s
        super().__init__(obs_dim + hyp, act_dim, action_low, action_high, seeds, hp, device)
        self.obs_dim, self.hyp_dim, self.x_dim = obs_dim, hyp, obs_dim + act_dim + 1
        self.memory = Memory(self.members, self.x_dim, hp["memory_hidden"], hyp)
        # Same per-seed generator for actor, critic (re-drawn identically, so the targets still
        # equal them) and then the memory: member j's init depends on seed j only.
        init_members_from_seeds([self.actor, self.critic, self.memory], self.seeds)
        self.memory.to(self.device)
        self.memory_opt = adam([*self.memory.encoder.parameters(), *self.memory.decoder.parameters()],
                               hp["memory_lr"])
        self.h0_opt = adam([self.memory.h0], hp["h0_lr"])

    # ---- the memory module --------------------------------------------------------------
    @staticmethod
    def transition(obs, act, rew):
        """x = [s, a, r]: [N, B, obs_dim + act_dim + 1]."""
        return torch.cat([obs, act, rew.reshape(*obs.shape[:-1], 1)], dim=-1)

    def embed(self, x):
        """normalize(E(x)) per transition: [N, B, x_dim] -> [N, B, H]."""
        return normalize(self.memory.encoder(x), self.hp["norm_eps"])

    def fold(self, h, x):
        """h <- normalize(mean over the set of normalize(E(x)) + h): h [N, H], x [N, B, x_dim]."""
        return normalize(self.embed(x).mean(dim=1) + h, self.hp["norm_eps"])

    def denoise_loss(self, x, h, rows=None):
        """Reconstruction MSE of D(x + noise, h) against x over the `rows` mask [N, B] (all rows if
        None); noise ~ N(0, (ae_noise * range)^2), range = max - min of each feature over those
        rows. Returns [N]."""
        n, b, d = x.shape
        if rows is None:
            rows = torch.ones(n, b, dtype=torch.bool, device=x.device)
        keep = rows[..., None]
        spread = (torch.where(keep, x, -math.inf).amax(dim=1)
                  - torch.where(keep, x, math.inf).amin(dim=1))  # [N, D]
        noisy = x + self.randn(b, d) * spread[:, None, :] * self.hp["ae_noise"]
        h = h[:, None, :].expand(n, b, h.shape[-1])
        recon = self.memory.decoder(torch.cat([noisy, h], dim=-1))
        per_row = ((recon - x) ** 2).mean(dim=-1)  # [N, B]
        return (per_row * rows).sum(dim=1) / rows.sum(dim=1)

    def memory_step(self, batch):
        """nbtpj/ALH train_mem_step: split the minibatch at a random k in [1, B - 2] into o_1 and
        o_2; h_1 = E-mean(o_1), h = normalize(E-mean(o_2) + h_1 detached); loss = rec(o_1 | h_1)
        + rec(all | h) - w * (mse(h_1, h0) + mse(h, h0)). Then one step of h0 on rec(all | h0)."""
        x = self.transition(batch["obs"], batch["act"], batch["rew"])
        n, b, _ = x.shape
        if b < 3:
            raise ValueError(f"ALH's memory step needs batch_size >= 3, got {b}")
        eps, h0 = self.hp["norm_eps"], self.memory.h0
        k = 1 + uniform_ints(self.randn(1), b - 2)  # [N, 1], uniform on {1, ..., B - 2}
        first = torch.arange(b, device=x.device)[None, :] < k  # [N, B]: the rows of o_1
        e = self.embed(x)
        h_1 = (e * first[..., None]).sum(dim=1) / k
        h_2 = (e * ~first[..., None]).sum(dim=1) / (b - k)
        h = normalize(h_2 + h_1.detach(), eps)
        loss_h_1 = self.denoise_loss(x, h_1, first)
        loss_h = self.denoise_loss(x, h, None)
        diversity = -(((h_1 - h0.detach()) ** 2).mean(dim=-1) + ((h - h0.detach()) ** 2).mean(dim=-1))
        loss = loss_h_1 + loss_h + self.hp["diversity_weight"] * diversity
        self.memory_opt.zero_grad(set_to_none=True)
        loss.sum().backward()
        self.memory_opt.step()

        h0_loss = self.denoise_loss(x, h0, None)  # with the just-updated decoder
        self.h0_opt.zero_grad(set_to_none=True)
        h0_loss.sum().backward(inputs=[h0])  # h0 only, as the authors' h0 optimiser
        self.h0_opt.step()
        return {"memory_loss": loss.detach(), "rec_h1": loss_h_1.detach(), "rec_h": loss_h.detach(),
                "diversity": diversity.detach(), "h0_rec": h0_loss.detach()}

    @torch.no_grad()
    def hypothesis(self, batch):
        """nbtpj/ALH sample_encode: row i's h is the mean of normalize(E(x)) over m = B // 2
        transitions of the minibatch drawn with replacement and shifted so that row i is among
        them. E is per transition, so it runs once on the B rows and the sets are averaged with a
        count matrix (the same numbers as encoding the B x m gathered rows). Returns [N, B, H]."""
        x = self.transition(batch["obs"], batch["act"], batch["rew"])
        b = x.shape[1]
        m = self.hp["set_size"] or b // 2
        idx = uniform_ints(self.randn(b, m), b)  # [N, B, m]
        rows = torch.arange(b, device=x.device)[None, :, None]
        idx = (idx - idx.min(dim=-1, keepdim=True).values + rows) % b
        counts = torch.zeros(x.shape[0], b, b, device=x.device)
        counts.scatter_add_(2, idx, torch.ones_like(idx, dtype=counts.dtype))
        return torch.bmm(counts, self.embed(x)) / m

    # ---- TD3 on [s, h] --------------------------------------------------------------------
    def update(self, batch, step):
        diagnostics = {}
        if (self.total_it + 1) % self.hp["train_every"] == 0:  # TD3.update counts total_it
            diagnostics.update(self.memory_step(batch))
        h = self.hypothesis(batch)
        augmented = {**batch, "obs": torch.cat([batch["obs"], h], dim=-1),
                     "next_obs": torch.cat([batch["next_obs"], h], dim=-1)}  # same h for s and s'
        diagnostics.update(super().update(augmented, step))
        diagnostics["h_norm"] = per_member_mean(h.norm(dim=-1))
        return diagnostics

    @torch.no_grad()
    def act(self, obs, ctx=None, explore=False):
        """obs [N, obs_dim] and the rollout hypothesis ctx [N, H] (h0 when None) -> [N, act_dim]."""
        h = self.new_context(obs.shape[0]) if ctx is None else ctx
        return super().act(torch.cat([obs.to(h.dtype), h], dim=-1), None, explore)

    @torch.no_grad()
    def state_value(self, obs):
        """Q_1([s, h0], pi([s, h0])) for obs [N, B, obs_dim]: the value at an episode's first h."""
        h = self.memory.h0.detach()[:, None, :].expand(-1, obs.shape[1], -1)
        return super().state_value(torch.cat([obs, h], dim=-1))

    # ---- the rollout hypothesis (ALH-a's adaptive rollout) ------------------------------------
    def new_context(self, n):
        if n != self.members:
            raise ValueError(f"ALH holds one hypothesis per member: n={n}, members={self.members}")
        return self.memory.h0.detach().clone()

    def reset_context(self, ctx, mask):
        """Members whose episode just ended (mask [N] bool) restart from h0; the others keep h."""
        mask = torch.as_tensor(mask, device=self.device).reshape(-1, 1)
        return torch.where(mask, self.memory.h0.detach(), ctx)

    @torch.no_grad()
    def step_context(self, ctx, obs, action, reward):
        """Fold the step (s, a, r) just taken into h: obs [N, obs_dim], action [N, act_dim], reward [N]."""
        as_tensor = lambda v: torch.as_tensor(v, dtype=torch.float32, device=self.device)
        obs, action, reward = as_tensor(obs), as_tensor(action), as_tensor(reward)
        x = self.transition(obs[:, None, :], action[:, None, :], reward.reshape(-1, 1, 1))
        return self.fold(ctx, x)
