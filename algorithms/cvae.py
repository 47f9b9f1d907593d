"""EBP's behaviour-prior model G_omega: a conditional VAE after BCQ's VAE (sfujim/BCQ), with the
member axis of algorithms.nets. The Q-guided part of its loss (Eq. cvae_q) lives in
algorithms/ebp.py, which owns the critics; this module is the network and Eq. (Rec).

Encoder p_omega(s, a): concat(s, a) -> hidden -> hidden (ReLU) -> mean and log_std heads of a
latent of size 2 * |A|, log_std clamped to [-4, 15]. Decoder q_omega(s, z): concat(s, z) ->
hidden -> hidden (ReLU) -> |A|, squashed by scale * tanh(.) + bias onto the action bounds
(BCQ's max_action * tanh; the bias only matters for asymmetric bounds). Sampling without the
encoder (z ~ N(0, I), clipped) is EBP's `prior_z` (algorithms/ebp.py), whose clip is a switch.
"""
import torch
from torch import nn

from algorithms.base import per_member_mean
from algorithms.nets import Linear

LOG_STD_MIN, LOG_STD_MAX = -4.0, 15.0  # BCQ's clamp of the encoder's log std


class QCVAE(nn.Module):
    def __init__(self, members, obs_dim, act_dim, hidden, action_scale, action_bias):
        super().__init__()
        self.latent_dim = 2 * act_dim  # the paper's Q-CVAE table: z dimension 2 * |A|
        self.e1 = Linear(members, obs_dim + act_dim, hidden)
        self.e2 = Linear(members, hidden, hidden)
        self.mean = Linear(members, hidden, self.latent_dim)
        self.log_std = Linear(members, hidden, self.latent_dim)
        self.d1 = Linear(members, obs_dim + self.latent_dim, hidden)
        self.d2 = Linear(members, hidden, hidden)
        self.d3 = Linear(members, hidden, act_dim)
        self.register_buffer("scale", action_scale)
        self.register_buffer("bias", action_bias)

    def encode(self, obs, act):
        """-> mean, std of p_omega(z | s, a), each [N, B, latent]."""
        h = self.e2(self.e1(torch.cat([obs, act], dim=-1)).relu_()).relu_()  # in place: 1.05x
        log_std = self.log_std(h).clamp(LOG_STD_MIN, LOG_STD_MAX)
        return self.mean(h), torch.exp(log_std)

    def decode(self, obs, z):
        """q_omega(s, z): [N, B, obs], [N, B, latent] -> action [N, B, act] within the bounds."""
        h = self.d2(self.d1(torch.cat([obs, z], dim=-1)).relu_()).relu_()
        return self.scale * torch.tanh(self.d3(h)) + self.bias

    def forward(self, obs, act, eps):
        """Reparameterised pass: z = mean + std * eps (eps ~ N(0, I), not clipped, as BCQ).
        Returns the reconstruction, mean, std and z."""
        mean, std = self.encode(obs, act)
        z = mean + std * eps
        return self.decode(obs, z), mean, std, z


def recon_loss(recon, act):
    """First term of Eq. (Rec): (a - q_omega(s, z))^2, mean over batch and action dims (BCQ's
    F.mse_loss), per member -> [N]."""
    return per_member_mean((recon - act) ** 2)


def kl_elementwise(mean, std):
    """KL(N(mean, std^2) || N(0, 1)) per element in BCQ's form -0.5 (1 + log std^2 - mean^2 -
    std^2): [N, B, latent]."""
    return -0.5 * (1 + torch.log(std.pow(2)) - mean.pow(2) - std.pow(2))


def kl_loss(mean, std):
    """Second term of Eq. (Rec): the KL averaged over batch and latent dims, per member -> [N]."""
    return per_member_mean(kl_elementwise(mean, std))
