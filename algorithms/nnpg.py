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

`anchor_source` picks where the anchors come from (docs/alh_nnpg.md, NNPG choice 4): `executed`
(the default) the window of executed actions above; `sampled` the reading of the authors' related
IRA code, a FIFO of the actions of the replay-sampled minibatches (`SampledActions`, capacity
`nn_buffer_size`), where a~ is the nearest stored action for the first `anchor_warmup` updates
and then, of the `anchor_k` nearest distinct actions, the one the target critics value most.
"""
import math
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
    "nn_buffer_size": (200_000, "the anchor is searched among this many most recent stored actions "
                                "(anchor_source sampled: the FIFO's capacity)", ">= 1"),
    "anchor_source": ("executed", "anchors from the replay buffer's executed actions, or from a "
                                  "FIFO of the replay-sampled minibatch actions (IRA)",
                      ("executed", "sampled")),
    "anchor_k": (10, "sampled: a~ is the best-Q of the anchor_k nearest distinct actions (1: the "
                     "nearest)", ">= 1"),
    "anchor_warmup": (4000, "sampled: updates with the nearest action as a~ before best-Q-of-k "
                            "starts", ">= 0"),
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


_COMPILED = {}  # process-wide: each compiled kernel, or None once compilation has failed


def compiled_kernel(name="kernel"):
    """torch.compile(chunk_nearest) ("kernel") or of chunk_k_nearest ("k_kernel"), compiled on
    first use; None if compilation is unavailable."""
    if name not in _COMPILED:
        import torch._inductor.config as inductor_config
        inductor_config.compile_threads = 1  # compile in this process: no worker pool to outlive it
        function = {"kernel": chunk_nearest, "k_kernel": chunk_k_nearest}[name]
        _COMPILED[name] = torch.compile(function, dynamic=False, fullgraph=True)
    return _COMPILED[name]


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


# ---- anchor_source = sampled: the k nearest, and IRA's FIFO of sampled actions ----------------
INF_KEY = 0x7F800000 << 32  # the key of distance +inf at index 0: after every stored action
GROUP = 64  # consecutive candidates per group in the k-nearest search


def chunk_k_nearest(query, cols, groups, k):
    """The k smallest group keys of one chunk cols [N, A, C] of C / G groups of G consecutive
    candidates, groups [C / G] their indices: [N, B, k] int64. A group's key is its smallest
    Chebyshev distance's float bits << 32 | its index (a distance >= 0 has bits that sort as
    it does), a total order with ties to the lower index, whatever topk does with equal
    values; topk sorts C / G keys, not C."""
    d = (query[:, :, 0, None] - cols[:, None, 0, :]).abs()
    for j in range(1, query.shape[2]):
        d = torch.maximum(d, (query[:, :, j, None] - cols[:, None, j, :]).abs())
    n, b, c = d.shape
    nearest = d.view(n, b, groups.shape[0], c // groups.shape[0]).amin(dim=3)
    key = (nearest.view(torch.int32).to(torch.int64) << 32) | groups
    return key.topk(k, dim=2, largest=False).values


def chebyshev_k_nearest(query, rows, chunk, k, kernel=chunk_k_nearest):
    """Exact k nearest neighbours in L-inf distance among rows [N, C, A], nearest first, ties to
    the lower index: (index [N, B, k] into rows, distance [N, B, k]); fewer than k rows: the
    missing ones at distance +inf. Two stages: the k groups with the smallest keys hold the k
    nearest candidates (a group outside them has k groups before it, each with a candidate
    nearer than all of its own, or as near and of a lower index), then those k x G candidates
    are searched directly. Every chunk has `chunk` columns (the last padded with +inf), so a
    compiled kernel compiles once per shape."""
    n, b, a = query.shape
    count, group = rows.shape[1], math.gcd(chunk, GROUP)  # groups never straddle two chunks
    best = torch.full((n, b, k), INF_KEY, dtype=torch.int64, device=query.device)
    cols = rows.transpose(1, 2).contiguous()  # [N, A, C]: unit stride along the candidates
    for start in range(0, count, chunk):
        piece = cols[:, :, start:start + chunk]
        if piece.shape[2] < chunk:
            pad = piece.new_full((n, a, chunk - piece.shape[2]), float("inf"))
            piece = torch.cat([piece, pad], dim=2)
        groups = torch.arange(start // group, (start + chunk) // group, device=query.device)
        top = kernel(query, piece, groups, min(k, chunk // group))
        best = torch.cat([best, top], dim=2).topk(k, dim=2, largest=False).values
    # stage 2: every candidate of the k best groups (a group at +inf holds no stored action)
    index = ((best & 0xFFFFFFFF) * group)[..., None] + torch.arange(group, device=query.device)
    valid = ((best < INF_KEY)[..., None] & (index < count)).reshape(n, b, k * group)
    index = index.reshape(n, b, k * group).clamp_(max=count - 1)
    cand = rows[torch.arange(n, device=query.device)[:, None, None], index]  # [N, B, kG, A]
    d = (query[:, :, None, 0] - cand[..., 0]).abs()
    for j in range(1, a):
        d = torch.maximum(d, (query[:, :, None, j] - cand[..., j]).abs())
    key = ((d.view(torch.int32).to(torch.int64) << 32) | index).masked_fill_(~valid, INF_KEY)
    key = key.topk(k, dim=2, largest=False).values
    return key & 0xFFFFFFFF, (key >> 32).to(torch.int32).view(torch.float32)


_P1, _R1, _P2, _R2 = 2_147_483_647, 1_000_003, 2_147_483_629, 999_983  # primes < 2^31


def action_keys(bits):
    """A 62-bit key of each action's float bits [..., A] (int32): two polynomial hashes modulo
    primes below 2^31, in int64 without overflow. Equal actions have equal keys; a key is only
    a filter, equality is checked on the bits."""
    u = bits.to(torch.int64) & 0xFFFFFFFF
    h1 = torch.zeros(bits.shape[:-1], dtype=torch.int64, device=bits.device)
    h2 = torch.zeros_like(h1)
    for j in range(bits.shape[-1]):
        h1 = (h1 * _R1 + u[..., j]) % _P1
        h2 = (h2 * _R2 + u[..., j]) % _P2
    return h1 * _P2 + h2


class SampledActions:
    """IRA's anchor buffer, one per member: the `capacity` most recently pushed actions of the
    replay-sampled minibatches (every update pushes its B), a FIFO [N, capacity, A].

    IRA searches torch.unique of this buffer, so its k neighbours are k different actions. The
    same set without sorting 2e5 rows per update: `newest` marks the newest copy of each
    distinct (bitwise) action, and only those rows are searched. The row that leaves is the
    oldest, so if it is marked it is its action's only copy. Rows [0, size) are filled, `ptr`
    is the next row to write; saved with the agent's checkpoint (a plain helper object)."""

    def __init__(self, members, capacity, act_dim, device):
        self.actions = torch.zeros(members, capacity, act_dim, device=device)
        self.newest = torch.zeros(members, capacity, dtype=torch.bool, device=device)
        self.keys = torch.zeros(members, capacity, dtype=torch.int64, device=device)
        self.ptr, self.size = 0, 0

    def push(self, actions):
        """Append actions [N, B, A] in order (the oldest leave); each one's older copies, in
        the push or in the FIFO, stop being candidates."""
        capacity = self.actions.shape[1]
        actions = actions[:, -capacity:]  # older rows would be overwritten within this push
        b = actions.shape[1]
        bits = actions.contiguous().view(torch.int32)
        keys = action_keys(bits)
        # in the push: a row with an equal row after it is an older copy
        pairs = torch.triu(keys[:, :, None] == keys[:, None, :], diagonal=1)
        member, row, later = pairs.nonzero(as_tuple=True)
        copy = (bits[member, row] == bits[member, later]).all(dim=-1)
        newest = torch.ones_like(keys, dtype=torch.bool)
        newest[member[copy], row[copy]] = False
        # in the FIFO: a table of the pushed keys' low 16 bits picks the few stored rows that
        # may be copies (one gather, not a search per row), then keys and bits are compared
        table = torch.zeros(keys.shape[0], 1 << 16, dtype=torch.bool, device=keys.device)
        table.scatter_(1, keys & 0xFFFF, True)
        member, row = table.gather(1, self.keys[:, :self.size] & 0xFFFF).nonzero(as_tuple=True)
        key_equal = self.keys[member, row][:, None] == keys[member]  # [hits, B]
        # the first pushed row with that key (two different pushed actions with one 62-bit key
        # could hide a copy: odds ~1e-14 per push)
        pushed = key_equal.int().argmax(dim=1)
        same = key_equal.any(dim=1) & (self.actions[member, row].view(torch.int32)
                                        == bits[member, pushed]).all(dim=-1)
        self.newest[member[same], row[same]] = False
        slots = (self.ptr + torch.arange(b, device=actions.device)) % capacity
        self.actions[:, slots] = actions
        self.newest[:, slots] = newest
        self.keys[:, slots] = keys
        self.ptr = (self.ptr + b) % capacity
        self.size = min(self.size + b, capacity)

    def candidates(self):
        """The searched rows [N, size, A]: the filled rows, each older copy as +inf (never
        nearer than a stored action; the stored rows stay finite, as the checkpoint's
        non-finite check wants)."""
        return self.actions[:, :self.size].masked_fill(~self.newest[:, :self.size, None],
                                                        float("inf"))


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
        self.sampled = None  # anchor_source executed: the replay buffer's actions, no copy
        if hp["anchor_source"] == "sampled":
            self.sampled = SampledActions(self.members, hp["nn_buffer_size"], act_dim, self.device)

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

    def _search(self, query, segments, k=None):
        """Nearest (k None, over segments) or k nearest (over rows = segments), compiled where
        it works (one warning line if not)."""
        name = "kernel" if k is None else "k_kernel"
        kernel = compiled_kernel(name) if self.hp["nn_compile"] else None
        if kernel is not None and _get_current_dispatch_mode() is None:
            # (under a TorchDispatchMode, e.g. FlopCounterMode, dynamo compiles nothing: eager)
            try:
                if k is None:
                    return chebyshev_nearest_compiled(query, segments, self.chunk, kernel)
                return chebyshev_k_nearest(query, segments, self.chunk, k, kernel)
            except Exception as error:  # compilation failed (e.g. no C++ compiler): eager
                _COMPILED[name] = None
                reason = str(error).strip().splitlines()[0][:200] if str(error).strip() else ""
                print(f"NNPG: torch.compile of the nearest-neighbour search failed "
                      f"({type(error).__name__}: {reason}); using the eager search",
                      file=sys.stderr, flush=True)
        if k is None:
            return chebyshev_nearest(query, segments, self.chunk)
        return chebyshev_k_nearest(query, segments, self.chunk, k)

    @torch.no_grad()
    def sampled_anchor(self, obs, query):
        """anchor_source sampled: (a~ [N, B, A], its distance [N, B], its rank [N, B] among the
        nearest). For the first anchor_warmup updates (and with anchor_k 1) the nearest stored
        action; then, of the anchor_k nearest distinct ones, the one with the largest
        min_n Q'_n(s, a) (the target critics, as IRA ranks them), the nearer on a tie."""
        if self.sampled.size == 0:
            raise RuntimeError("NNPG (anchor_source sampled) searches the actions of earlier "
                               "minibatches: update() pushes them; none pushed yet")
        stored, k = self.sampled.actions, self.hp["anchor_k"]
        rows = self.sampled.candidates()
        if k == 1 or self.total_it <= self.hp["anchor_warmup"]:
            idx, dist = self._search(query, [(rows, 0)])
            return stored[self._member_index, idx], dist, torch.zeros_like(dist)
        idx, dist = self._search(query, rows, k)  # [N, B, k]
        n, b, _ = query.shape
        candidates = stored[self._member_index[:, :, None], idx]  # [N, B, k, A]
        found = torch.isfinite(dist)  # fewer than k distinct actions stored: +inf for the rest
        candidates = torch.where(found[..., None], candidates, candidates[:, :, :1])
        q = torch.stack(self.critic_target(
            obs[:, :, None].expand(-1, -1, k, -1).reshape(n, b * k, -1),
            candidates.reshape(n, b * k, -1))).min(dim=0).values.reshape(n, b, k)
        rank = q.masked_fill(~found, float("-inf")).argmax(dim=2, keepdim=True)
        anchor = candidates.gather(2, rank[..., None].expand(-1, -1, -1, self.act_dim))
        return anchor[:, :, 0], dist.gather(2, rank)[..., 0], rank[..., 0].float()

    def update(self, batch, step):
        if self.sampled is not None:  # IRA: each update's minibatch actions, before its search
            self.sampled.push(batch["act"])
        return super().update(batch, step)

    def actor_step(self, batch, step):
        self._mu = self.mu_at(step)
        return super().actor_step(batch, step)

    def actor_loss(self, batch):
        """-Q_1(s, pi(s)) + mu * (pi(s) - a~)^2, per member; a~ is a constant."""
        obs = batch["obs"]
        action = self.actor(obs)
        q = self.critic.heads[0](torch.cat([obs, action], dim=-1))
        extra = {}
        if self.sampled is None:
            anchor, dist = self.nearest(action.detach())
        else:
            anchor, dist, rank = self.sampled_anchor(obs, action.detach())
            extra["nn_rank"] = per_member_mean(rank)  # 0: the nearest was chosen
        squared = (action - anchor) ** 2
        if self.hp["sup_reduce"] == "sum":
            squared = squared.sum(dim=-1)
        guide = per_member_mean(squared)
        loss = -per_member_mean(q) + self._mu * guide
        return loss, {"nn_loss": guide.detach(), "nn_dist": per_member_mean(dist),
                      "mu": torch.full((self.members,), self._mu, device=self.device), **extra}
