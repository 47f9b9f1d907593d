"""EBP's mechanism diagnostics (docs/ebp.md, "Mechanism diagnostics"): is the Q-CVAE's support
set diverse, is its latent in use, and does the anchor beat the actor's own action?

Pure functions of tensors the update already holds (the anchor pass and the CVAE pass), so they
cost no extra network pass. Each returns one value per member, shape [N]."""
import torch

from algorithms.cvae import kl_elementwise

# A latent dimension counts as active when its KL to the prior, averaged over the batch, is above
# this many nats: the usual posterior-collapse threshold (a dimension the decoder can ignore
# carries ~0 nats; 0.01 nats is far below what a used dimension carries).
KL_ACTIVE_THRESHOLD = 0.01


def support_spread(support, q_support):
    """support [N, B, H, A] (the H decoded actions per state), q_support [N, B, H] (their target-Q)
    -> (action spread, Q spread), each [N]: the std over the H samples (population std, so H
    identical samples give exactly 0), averaged over the action dims and the states."""
    action_std = support.std(dim=2, correction=0).mean(dim=(1, 2))
    q_std = q_support.std(dim=2, correction=0).mean(dim=1)
    return action_std, q_std


def anchor_beats_actor(q_support, q_actor):
    """Fraction of states whose anchor (the support set's best target-Q) is strictly above the
    target-Q of pi(s): q_support [N, B, H], q_actor [N, B] -> [N]."""
    return (q_support.max(dim=2).values > q_actor).float().mean(dim=1)


def anchor_actor_distance(anchor, pi):
    """Mean over states of the Euclidean distance ||a~ - pi(s)||_2 in action units:
    anchor, pi [N, B, A] -> [N]."""
    return (anchor - pi).norm(dim=-1).mean(dim=1)


def kl_per_dim(mean, std):
    """KL(N(mean, std^2) || N(0, 1)) of each latent dimension, averaged over the batch:
    [N, B, L] -> [N, L]. Its mean over L is Eq. (Rec)'s KL term (algorithms/cvae.kl_loss)."""
    return kl_elementwise(mean, std).mean(dim=1)


def kl_summary(kl_dims, threshold=KL_ACTIVE_THRESHOLD):
    """kl_dims [N, L] -> {kl_active_dims, kl_dim_min, kl_dim_median, kl_dim_max}, each [N]:
    fixed columns whatever |A| (the latent has L = 2 |A| dims). The median is the midpoint of
    the two middle values for an even L (torch.quantile)."""
    return {"kl_active_dims": (kl_dims > threshold).float().sum(dim=1),
            "kl_dim_min": kl_dims.min(dim=1).values,
            "kl_dim_median": torch.quantile(kl_dims, 0.5, dim=1),
            "kl_dim_max": kl_dims.max(dim=1).values}
