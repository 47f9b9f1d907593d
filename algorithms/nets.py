"""Networks with a leading member axis (one process trains N independent seeds at once), their
per-seed initialisations, the critic update the TD3 and SAC families share, and the optimiser.

A member's weights live in slice [j] of every parameter, its data in slice [j] of every batch,
and every loss is summed over members of per-member means, so members never interact.
"""
import math
import sys

import torch
from torch import nn

from algorithms.base import per_member_mean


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
            # allocation and one pass less per hidden layer (studies/performance/overhead_ablation.py)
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


def init_xavier_from_seeds(modules: list, seeds: list[int]):
    """softlearning's (Keras glorot_uniform, zero bias) and pytorch-sac's / the BAC authors'
    (xavier_uniform_, zero bias) initialisation: weight ~ U(-b, b), b = sqrt(6 / (in + out)).
    Member j's slice is drawn from one generator seeded with seed j, so it does not depend on
    which other seeds share the process (as init_members_from_seeds)."""
    layers = [m for module in modules for m in module.modules() if isinstance(m, Linear)]
    with torch.no_grad():
        for j, seed in enumerate(seeds):
            gen = torch.Generator().manual_seed(seed)
            for layer in layers:
                fan_in, fan_out = layer.weight.shape[1:]
                bound = math.sqrt(6.0 / (fan_in + fan_out))
                draw = torch.rand(layer.weight[j].shape, generator=gen, dtype=layer.weight.dtype)
                layer.weight[j].copy_(draw * 2 * bound - bound)
                layer.bias[j].zero_()


def critic_update(critic: Critics, optimizer, batch, y):
    """One step on Eq. critics, L_Q = sum_n (Q_n(s, a) - y)^2 with per-member batch means, towards
    the target y [N, B, 1] of each algorithm (TD3's, SAC's soft one). Returns the diagnostics."""
    qs = critic(batch["obs"], batch["act"])
    per_member = sum(per_member_mean((q - y) ** 2) for q in qs)
    optimizer.zero_grad(set_to_none=True)
    per_member.sum().backward()
    optimizer.step()
    return {"critic_loss": per_member.detach(), "q_mean": per_member_mean(qs[0]).detach()}


def soft_update(target: nn.Module, source: nn.Module, tau: float):
    """theta' <- tau * theta + (1 - tau) * theta' (sfujim/TD3), in place over all parameters.

    torch._foreach_lerp_ is a private torch API (torch.optim's foreach paths use it). On one CPU
    thread it dispatches to the per-tensor lerp_ (42 us per TD3 update) with 8 us of its own
    (studies/performance/measured/n1_overhead.json); the gain it is kept for, one kernel launch on CUDA
    instead of one per tensor, is not measured yet."""
    with torch.no_grad():
        torch._foreach_lerp_(list(target.parameters()), list(source.parameters()), tau)


class FusedAdam(torch.optim.Adam):
    """torch.optim.Adam(fused=True) whose step() calls the fused kernel directly.

    Same kernel, same state (exp_avg, exp_avg_sq, step per parameter, so state_dict and
    checkpoints are torch's own) and bit-identical results; what it skips is the per-call Python
    of Optimizer.step (state look-ups, grouping by device, profiler hooks). It calls the private
    torch APIs torch._fused_adam_ and torch._foreach_add_, for a measured gain of 1.5-3.8 % per
    TD3 update (N = 1, hidden 256, one CPU thread, against torch's own fused step: 5.46 against
    5.54 ms in studies/performance/measured/n1_overhead.txt; the range in studies/performance/README.md). The first step creates
    torch's own lazy state (Adam._init_group with fused=True: a float32 zero `step` on the
    parameter's device, zero moments) and takes the direct path too, since torch's step()
    imports torch._dynamo (about 2 s of a process's start: studies/performance/README.md, "Process
    start"); a step with a missing gradient or several parameter groups goes through torch's
    own step()."""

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
        if lists is None and closure is None:
            lists = self._lists = self._cache(first_step=True)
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

    def _cache(self, first_step=False):
        """The direct path's lists, when it applies: one group, plain Adam, every parameter
        with a state on one device and dtype (what a fused call takes). first_step: a
        parameter without state gets torch's initial one, when every parameter has a gradient
        (as Adam._init_group makes it)."""
        if len(self.param_groups) != 1:
            return None
        group = self.param_groups[0]
        params = group["params"]
        if (group["amsgrad"] or group["differentiable"] or group.get("decoupled_weight_decay")
                or torch.is_tensor(group["lr"]) or len({(p.device, p.dtype) for p in params}) != 1):
            return None
        if first_step and all(p.grad is not None for p in params):
            for p in params:
                if not self.state[p]:
                    self.state[p].update(
                        step=torch.zeros((), dtype=torch.float32, device=p.device),
                        exp_avg=torch.zeros_like(p, memory_format=torch.preserve_format),
                        exp_avg_sq=torch.zeros_like(p, memory_format=torch.preserve_format))
        if any(not self.state.get(p) for p in params):
            return None
        state = [self.state[p] for p in params]
        return (list(params), [s["exp_avg"] for s in state], [s["exp_avg_sq"] for s in state],
                [s["step"] for s in state])


def _optimizer_methods_eager():
    """torch.optim.Optimizer wraps add_param_group (which __init__ calls), state_dict,
    load_state_dict and zero_grad in torch._disable_dynamo, which imports torch._dynamo on the
    first call only to keep these methods out of torch.compile graphs: about 2 s of every
    training process's start (studies/performance/README.md, "Process start"). No optimizer is
    compiled in the suite, and in eager mode the disabled form and the function are one call,
    so each wrapper is handed its own function as the disabled form through the private
    attribute torch._compile caches it in (a torch without that attribute ignores it). Only
    while torch._dynamo is not loaded: once it is, nothing is saved and torch's own stands."""
    if "torch._dynamo" in sys.modules:
        return
    for name in ("add_param_group", "state_dict", "load_state_dict", "zero_grad"):
        function = getattr(getattr(torch.optim.Optimizer, name), "__wrapped__", None)
        if function is not None and getattr(function, "__dynamo_disable", None) is None:
            setattr(function, "__dynamo_disable", function)


def adam(params, lr):
    """Adam over the stacked parameters: elementwise, so members stay independent.

    The fused kernel (one pass per parameter; same update rule, rounding-level differences from
    foreach) called through FusedAdam where the device has one, else torch's foreach
    implementation. On one CPU thread the fused step costs about half of foreach's
    (studies/performance/overhead_ablation.py)."""
    params = list(params)
    _optimizer_methods_eager()
    if hasattr(torch, "_fused_adam_"):
        try:
            return FusedAdam(params, lr)
        except (RuntimeError, ValueError):  # no fused Adam for this device or dtype
            pass
    return torch.optim.Adam(params, lr=lr, foreach=True)
