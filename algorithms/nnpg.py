"""NNPG, the EBP paper's nearest-neighbour policy guidance baseline (after NNAC, Shen et al.
2021): TD3 with d = 1 whose actor loss adds mu * (pi(s) - a~)^2, a~ the stored action nearest to
pi(s) in Chebyshev distance, a~ = argmin_a ||pi(s) - a||_inf over the most recent `nn_buffer_size`
actions of the replay buffer (paper Eq. nn_exploreation_baseline1). mu decays by `decay_rate`
every `decay_every` environment steps (paper Eq. decay_). See docs/alh_nnpg.md.

The search is exact and is the method's cost: one batched search per actor step over all B
states of all N members, looping over the action window in chunks of `nn_chunk` with a running
min / argmin, on the training device, reading the replay buffer's ring storage in place. With
`nn_compile` (the default) each chunk runs as one torch.compile'd kernel (same indices and
distances, 2.3-3x faster on one CPU thread: benchmarks/nnpg_search_cost.py); where compilation
fails (no C++ compiler, no triton) the eager search takes over after one warning line.
"""
import sys

import torch
from torch.utils._python_dispatch import _get_current_dispatch_mode

from algorithms.base import per_member_mean
from algorithms.registry import ConfigError
from algorithms.td3 import HYPERPARAMS as TD3_HYPERPARAMS
from algorithms.td3 import TD3

HYPERPARAMS = {
    **TD3_HYPERPARAMS,
    "start_steps": (10_000, "uniform random actions before the policy acts", ">= 0"),
    "policy_freq": (1, "policy update frequency d: actor and targets every critic step", ">= 1"),
    "mu": (1.0, "initial weight mu of the nearest-neighbour term mu * (pi(s) - a~)^2", ">= 0"),
    "decay_rate": (0.97, "mu <- decay_rate * mu every decay_every environment steps", "(0, 1]"),
    "decay_every": (20_000, "environment steps between two decays of mu", ">= 1"),
    "nn_buffer_size": (200_000, "the anchor is searched among this many most recent stored actions",
                       ">= 1"),
    "nn_chunk": (0, "stored actions per chunk of the exact search; 0: 1024 on CPU (cache), 8192 "
                    "when compiled, 16384 on CUDA", ">= 0"),
    "nn_compile": (True, "run each chunk of the search as one torch.compile'd kernel (same "
                         "results; eager if compilation fails)"),
    "sup_reduce": ("mean", "(pi(s) - a~)^2 over action dims: mean (F.mse_loss) or sum (||.||_2^2)",
                   ("mean", "sum")),
}


def chebyshev_nearest(query, segments, chunk):
    """Exact nearest neighbours in L-inf distance.

    query [N, B, A]; segments: a list of (rows [N, C_k, A], first) pieces of the candidate set,
    `first` the storage index of the piece's row 0. Returns (index [N, B] into storage, distance
    [N, B]). Ties keep the earliest candidate in segment order. Memory per chunk: 2 N B chunk.
    The distance is built one action dimension at a time, max_k |q_k - a_k|, into preallocated
    [N, B, chunk] blocks: 1.7x faster than torch.cdist(p=inf) on a CPU (benchmarks/
    overhead_ablation.py), with the same indices, distances and ties."""
    n, b, a = query.shape
    best = torch.full((n, b), float("inf"), device=query.device, dtype=query.dtype)
    best_idx = torch.zeros(n, b, dtype=torch.long, device=query.device)
    dist = torch.empty(n, b, chunk, device=query.device, dtype=query.dtype)
    term = torch.empty_like(dist)
    for rows, first in segments:
        cols = rows.transpose(1, 2).contiguous()  # [N, A, C]: unit stride along the candidates
        for start in range(0, cols.shape[2], chunk):
            stop = min(cols.shape[2], start + chunk)
            d, t = dist[:, :, :stop - start], term[:, :, :stop - start]
            torch.sub(query[:, :, 0:1], cols[:, None, 0, start:stop], out=d).abs_()
            for k in range(1, a):
                torch.sub(query[:, :, k:k + 1], cols[:, None, k, start:stop], out=t).abs_()
                torch.maximum(d, t, out=d)
            value, arg = d.min(dim=2)
            better = value < best
            best = torch.where(better, value, best)
            best_idx = torch.where(better, arg + (first + start), best_idx)
    return best_idx, best


def chunk_nearest(query, cols):
    """min / argmin over one chunk cols [N, A, C] of max_k |q_k - a_k|: the search's inner
    kernel, written to compile into one fused loop. Returns (distance [N, B], index [N, B])."""
    d = (query[:, :, 0, None] - cols[:, None, 0, :]).abs()
    for k in range(1, query.shape[2]):
        d = torch.maximum(d, (query[:, :, k, None] - cols[:, None, k, :]).abs())
    return d.min(dim=2)


_COMPILED = {}  # process-wide: the compiled kernel, or None once compilation has failed


def compiled_kernel():
    """torch.compile(chunk_nearest), compiled on first use; None if compilation is unavailable."""
    if "kernel" not in _COMPILED:
        import torch._inductor.config as inductor_config
        inductor_config.compile_threads = 1  # compile in this process: no worker pool to outlive it
        _COMPILED["kernel"] = torch.compile(chunk_nearest, dynamic=False, fullgraph=True)
    return _COMPILED["kernel"]


def chebyshev_nearest_compiled(query, segments, chunk, kernel):
    """chebyshev_nearest with every chunk through `kernel` (chunk_nearest compiled): the chunks
    have one fixed size, the last one padded with +inf candidates (never nearer than a stored
    action), so the kernel compiles once per (N, B, A, chunk). Same results and ties."""
    n, b, a = query.shape
    best = torch.full((n, b), float("inf"), device=query.device, dtype=query.dtype)
    best_idx = torch.zeros(n, b, dtype=torch.long, device=query.device)
    for rows, first in segments:
        cols = rows.transpose(1, 2).contiguous()
        for start in range(0, cols.shape[2], chunk):
            piece = cols[:, :, start:start + chunk]
            if piece.shape[2] < chunk:
                pad = piece.new_full((n, a, chunk - piece.shape[2]), float("inf"))
                piece = torch.cat([piece, pad], dim=2)
            value, arg = kernel(query, piece)
            better = value < best
            best = torch.where(better, value, best)
            best_idx = torch.where(better, arg + (first + start), best_idx)
    return best_idx, best


class NNPG(TD3):
    HYPERPARAMS = HYPERPARAMS

    def __init__(self, obs_dim, act_dim, action_low, action_high, seeds, hp, device):
        super().__init__(obs_dim, act_dim, action_low, action_high, seeds, hp, device)
        for key in ("nn_buffer_size", "decay_every"):
            if hp[key] <= 0:
                raise ConfigError(f"bad value {hp[key]} for '{key}': must be > 0")
        self.replay = None
        self._mu = hp["mu"]
        self._member_index = torch.arange(self.members, device=self.device)[:, None]
        if hp["nn_chunk"] < 0:
            raise ConfigError(f"bad value {hp['nn_chunk']} for 'nn_chunk': must be >= 0")
        self.chunk = hp["nn_chunk"] or (16_384 if self.device.type == "cuda"
                                        else 8192 if hp["nn_compile"] else 1024)

    def mu_at(self, step):
        """Paper Eq. decay_: mu0 * decay_rate ** (step // decay_every), step = environment steps."""
        return self.hp["mu"] * self.hp["decay_rate"] ** (int(step) // self.hp["decay_every"])

    def action_window(self):
        """The most recent min(nn_buffer_size, size) stored actions as at most two contiguous
        views of the replay ring storage [N, capacity, A] (no copy), oldest first, each with the
        storage index of its first row."""
        if self.replay is None or self.replay.size == 0:
            raise RuntimeError("NNPG searches the replay buffer's actions: attach_replay() a "
                               "non-empty buffer before update()")
        r = self.replay
        acts, count = r.storage["act"], min(int(self.hp["nn_buffer_size"]), r.size)
        start = r.ptr - count
        if start >= 0:
            return [(acts[:, start:r.ptr], start)]
        pieces = [(acts[:, r.capacity + start:], r.capacity + start)]  # the wrapped-around tail
        if r.ptr > 0:
            pieces.append((acts[:, :r.ptr], 0))
        return pieces

    @torch.no_grad()
    def nearest(self, query):
        """a~ [N, B, A] and its Chebyshev distance [N, B] for the policy actions query [N, B, A]."""
        idx, dist = self._search(query, self.action_window())
        return self.replay.storage["act"][self._member_index, idx], dist

    def _search(self, query, segments):
        kernel = compiled_kernel() if self.hp["nn_compile"] else None
        if kernel is not None and _get_current_dispatch_mode() is None:
            # (under a TorchDispatchMode, e.g. FlopCounterMode, dynamo compiles nothing: eager)
            try:
                return chebyshev_nearest_compiled(query, segments, self.chunk, kernel)
            except Exception as error:  # compilation failed (e.g. no C++ compiler): eager
                _COMPILED["kernel"] = None
                reason = str(error).strip().splitlines()[0][:200] if str(error).strip() else ""
                print(f"NNPG: torch.compile of the nearest-neighbour search failed "
                      f"({type(error).__name__}: {reason}); using the eager search",
                      file=sys.stderr, flush=True)
        return chebyshev_nearest(query, segments, self.chunk)

    def actor_step(self, batch, step):
        self._mu = self.mu_at(step)
        return super().actor_step(batch, step)

    def actor_loss(self, batch):
        """-Q_1(s, pi(s)) + mu * (pi(s) - a~)^2, per member; a~ is a constant."""
        obs = batch["obs"]
        action = self.actor(obs)
        q = self.critic.heads[0](torch.cat([obs, action], dim=-1))
        anchor, dist = self.nearest(action.detach())
        squared = (action - anchor) ** 2
        if self.hp["sup_reduce"] == "sum":
            squared = squared.sum(dim=-1)
        guide = per_member_mean(squared)
        loss = -per_member_mean(q) + self._mu * guide
        return loss, {"nn_loss": guide.detach(), "nn_dist": per_member_mean(dist),
                      "mu": torch.full((self.members,), self._mu, device=self.device)}
