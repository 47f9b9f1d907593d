"""Networks with a leading member axis: one process trains N independent seeds at once.

A member's weights live in slice [j] of every parameter, its data in slice [j] of every batch,
and every loss is summed over members of per-member means, so members never interact.
"""
import math

import torch
from torch import nn


class Linear(nn.Module):
    """N independent affine maps: x [N, B, in] -> x @ weight [N, in, out] + bias [N, 1, out]."""

    def __init__(self, members: int, in_features: int, out_features: int):
        super().__init__()
        self.weight = nn.Parameter(torch.empty(members, in_features, out_features))
        self.bias = nn.Parameter(torch.empty(members, 1, out_features))
        # torch.nn.Linear's default init (kaiming_uniform with a=sqrt(5)): U(-1/sqrt(in), 1/sqrt(in))
        bound = 1.0 / math.sqrt(in_features)
        nn.init.uniform_(self.weight, -bound, bound)
        nn.init.uniform_(self.bias, -bound, bound)

    def forward(self, x):
        return torch.baddbmm(self.bias, x, self.weight)


class MLP(nn.Module):
    """Linear -> ReLU -> ... -> Linear, every layer with the member axis."""

    def __init__(self, members: int, sizes: list[int]):
        super().__init__()
        self.layers = nn.ModuleList(Linear(members, i, o) for i, o in zip(sizes[:-1], sizes[1:]))

    def forward(self, x):
        for layer in self.layers[:-1]:
            # in place on the layer's fresh output (baddbmm's backward does not need it): one
            # allocation and one pass less per hidden layer (benchmarks/overhead_ablation.py)
            x = layer(x).relu_()
        return self.layers[-1](x)

    @property
    def last(self) -> Linear:
        return self.layers[-1]


class Actor(nn.Module):
    """Deterministic policy pi(s) = scale * tanh(MLP(s)) + bias (sfujim/TD3's max_action * tanh)."""

    def __init__(self, members, obs_dim, act_dim, hidden, action_scale, action_bias):
        super().__init__()
        self.net = MLP(members, [obs_dim, hidden, hidden, act_dim])
        self.register_buffer("scale", action_scale)
        self.register_buffer("bias", action_bias)

    def forward(self, obs):
        return self.scale * torch.tanh(self.net(obs)) + self.bias


class Critics(nn.Module):
    """n_critics independent Q(s, a) heads on concat(s, a) (1 for DDPG, 2 for TD3's twins)."""

    def __init__(self, members, obs_dim, act_dim, hidden, n_critics):
        super().__init__()
        self.heads = nn.ModuleList(
            MLP(members, [obs_dim + act_dim, hidden, hidden, 1]) for _ in range(n_critics))

    def forward(self, obs, act) -> list:
        sa = torch.cat([obs, act], dim=-1)
        return [head(sa) for head in self.heads]


def init_members_from_seeds(modules: list, seeds: list[int]):
    """Re-draw member j's slice of every parameter of `modules` (in order) from one generator
    seeded with seed j, so a member's initial weights do not depend on which other seeds share
    its process. Same distribution as torch.nn.Linear's default: U(-1/sqrt(in), 1/sqrt(in))."""
    layers = [m for module in modules for m in module.modules() if isinstance(m, Linear)]
    with torch.no_grad():
        for j, seed in enumerate(seeds):
            gen = torch.Generator().manual_seed(seed)
            for layer in layers:
                bound = 1.0 / math.sqrt(layer.weight.shape[1])
                for p in (layer.weight, layer.bias):
                    draw = torch.rand(p[j].shape, generator=gen, dtype=p.dtype)
                    p[j].copy_(draw * 2 * bound - bound)


def soft_update(target: nn.Module, source: nn.Module, tau: float):
    """theta' <- tau * theta + (1 - tau) * theta' (sfujim/TD3), in place over all parameters."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


class FusedAdam(torch.optim.Adam):
    """torch.optim.Adam(fused=True) whose step() calls the fused kernel directly.

    Same kernel, same state (exp_avg, exp_avg_sq, step per parameter, so state_dict and
    checkpoints are torch's own) and bit-identical results; what it skips is the per-call Python
    of Optimizer.step (state look-ups, grouping by device, profiler hooks): ~80 us per step, up
    to 10 % of a TD3 update on one CPU thread (benchmarks/n1_overhead.py). The first step, a
    step with a missing gradient, several parameter groups or a freshly loaded state go
    through torch's own step()."""

    def __init__(self, params, lr):
        super().__init__(params, lr=lr, fused=True)
        self._lists = None  # (params, exp_avgs, exp_avg_sqs, steps) of the one group

    def load_state_dict(self, state_dict):
        super().load_state_dict(state_dict)
        self._lists = None  # the state tensors were replaced

    def zero_grad(self, set_to_none: bool = True):
        if not set_to_none:
            return super().zero_grad(set_to_none=False)
        for group in self.param_groups:
            for p in group["params"]:
                p.grad = None

    @torch.no_grad()
    def step(self, closure=None):
        lists = self._lists
        if (closure is not None or lists is None
                or any(p.grad is None for p in lists[0])):
            loss = super().step(closure)
            self._lists = self._cache()
            return loss
        params, exp_avgs, exp_avg_sqs, steps = lists
        group = self.param_groups[0]
        beta1, beta2 = group["betas"]
        torch._foreach_add_(steps, 1)
        torch._fused_adam_(params, [p.grad for p in params], exp_avgs, exp_avg_sqs, [], steps,
                           amsgrad=False, lr=group["lr"], beta1=beta1, beta2=beta2,
                           weight_decay=group["weight_decay"], eps=group["eps"],
                           maximize=group["maximize"])
        return None

    def _cache(self):
        """The direct path's lists, when it applies: one group, plain Adam, every parameter
        with a state on one device and dtype (what a fused call takes)."""
        if len(self.param_groups) != 1:
            return None
        group = self.param_groups[0]
        params = group["params"]
        if (group["amsgrad"] or group["differentiable"] or group.get("decoupled_weight_decay")
                or torch.is_tensor(group["lr"]) or any(p not in self.state for p in params)
                or len({(p.device, p.dtype) for p in params}) != 1):
            return None
        state = [self.state[p] for p in params]
        return (list(params), [s["exp_avg"] for s in state], [s["exp_avg_sq"] for s in state],
                [s["step"] for s in state])


def adam(params, lr):
    """Adam over the stacked parameters: elementwise, so members stay independent.

    The fused kernel (one pass per parameter; same update rule, rounding-level differences from
    foreach) called through FusedAdam where the device has one, else torch's foreach
    implementation. On one CPU thread the fused step costs about half of foreach's
    (benchmarks/overhead_ablation.py)."""
    params = list(params)
    if hasattr(torch, "_fused_adam_"):
        try:
            return FusedAdam(params, lr)
        except (RuntimeError, ValueError):  # no fused Adam for this device or dtype
            pass
    return torch.optim.Adam(params, lr=lr, foreach=True)
