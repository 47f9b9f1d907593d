"""Checkpoint size and time with a filled replay buffer, plain layout vs "each observation once".

python studies/performance/checkpoint_cost.py [--task HalfCheetah-v5] [--algo td3] [--members 1]
    [--fill 100000 1000000] [--episode 1000] [--dir /tmp]

For each fill and buffer layout: an agent at the paper's widths, a full replay buffer of `fill`
transitions (episodes of `--episode` steps, built directly as a buffer state, not by stepping),
then the training loop's checkpoint path: CheckpointStore.save (torch.save, fsync, sha256,
rename) and load (sha256, torch.load, restore into a fresh agent and buffer). Prints bytes
(agent / replay / file), seconds, and the buffer's in-memory size and add() / sample() cost.
The replay buffer dominates; the compact layout stores each observation once.

    python studies/performance/checkpoint_cost.py --capacity 1e6 --fill 5e4 [--task Ant-v5]

A buffer of `--capacity` slots filled to `fill` by add() (a run's buffer before it wraps: a
2M-step run has 1M slots from step 0): the file as written (the filled slots) beside the file
when every tensor is written as torch.save writes a view, with its whole storage (what the files
were until 2026-12-23, algorithms/checkpoint.py, compact_tensor).
"""
import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
import envs  # noqa: E402
from algorithms import checkpoint as ckpt  # noqa: E402
from algorithms import registry  # noqa: E402
from algorithms.replay import ReplayBuffer  # noqa: E402


def synthetic_state(buffer, fill, episode, gen):
    """A buffer state of `fill` transitions (full ring, ptr 0) with an episode end every
    `episode` slots: what buffer.state_dict() returns after that many add() calls."""
    n, d, a = buffer.members, buffer.obs_dim, buffer.act_dim
    storage = {"obs": torch.randn(n, fill, d, generator=gen),
               "act": torch.rand(n, fill, a, generator=gen) * 2 - 1,
               "rew": torch.randn(n, fill, 1, generator=gen),
               "not_done": torch.ones(n, fill, 1)}
    state = {"layout": "compact" if buffer.compact else "plain", "capacity": fill, "members": n,
             "obs_dim": d, "act_dim": a, "ptr": 0, "size": fill,
             "generator": buffer.generator.get_state()}
    if not buffer.compact:
        storage["next_obs"] = torch.randn(n, fill, d, generator=gen)
        state["storage"] = {k: storage[k] for k in ReplayBuffer.FIELDS}
        return state
    ends = np.arange(episode - 1, fill, episode)
    if len(ends) == 0 or ends[-1] != fill - 1:
        ends = np.append(ends, fill - 1)  # the newest transition's next_obs is always a final
    next_index = ((torch.arange(fill, dtype=torch.int32) + 1) % fill).expand(n, -1).clone()
    next_index[:, torch.as_tensor(ends)] = torch.arange(fill, fill + len(ends), dtype=torch.int32)
    is_final = np.zeros((n, fill), dtype=bool)
    is_final[:, ends] = True
    state.update(storage=storage, next_index=next_index,
                 finals=torch.randn(n, len(ends), d, generator=gen),
                 final_count=np.full(n, len(ends), dtype=np.int64), is_final=is_final,
                 pending=storage["obs"][:, 0].numpy().copy())
    return state


def per_call(fn, calls):
    start = time.perf_counter()
    for _ in range(calls):
        fn()
    return (time.perf_counter() - start) / calls


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="HalfCheetah-v5")
    parser.add_argument("--algo", default="td3")
    parser.add_argument("--members", type=int, default=1)
    parser.add_argument("--fill", type=float, nargs="+", default=[1e5, 1e6])
    parser.add_argument("--episode", type=int, default=1000)
    parser.add_argument("--capacity", type=float, default=None,
                        help="slots of a buffer filled to each --fill by add() (default: fill, full)")
    parser.add_argument("--dir", default=None, help="where to write (default: a temp folder)")
    parser.add_argument("--threads", type=int, default=1)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    env = envs.make(args.task, 0)
    obs_dim, act_dim = env.observation_space.shape[0], env.action_space.shape[0]
    hp = registry.resolve(args.algo, {})
    seeds = list(range(args.members))
    root = Path(tempfile.mkdtemp(prefix="ckpt_cost_", dir=args.dir))
    print(f"{args.algo} on {args.task} (obs {obs_dim}, act {act_dim}), {args.members} member(s), "
          f"torch {torch.__version__}, writing to {root}")
    try:
        if args.capacity is not None:
            partly_filled(args, obs_dim, act_dim, root)
            return
        print(f"{'fill':>9} {'layout':>8} {'memory MiB':>10} {'agent MiB':>9} {'replay MiB':>10} "
              f"{'file MiB':>8} {'save s':>7} {'load s':>7} {'add us':>7} {'sample us':>10}")
        for fill in map(int, args.fill):
            for compact in (False, True):
                gen = torch.Generator().manual_seed(0)
                agent = registry.agent_class(args.algo)(obs_dim, act_dim, env.action_space.low,
                                                        env.action_space.high, seeds, hp, "cpu")
                buffer = ReplayBuffer(args.members, obs_dim, act_dim, fill, "cpu", compact=compact)
                buffer.load_state_dict(synthetic_state(buffer, fill, args.episode, gen))
                agent.attach_replay(buffer)
                sample_us = per_call(lambda: buffer.sample(256), 200) * 1e6
                obs = np.zeros((args.members, obs_dim), np.float32)
                act = np.zeros((args.members, act_dim), np.float32)
                rew, nd = np.zeros(args.members, np.float32), np.ones(args.members, np.float32)
                add_us = per_call(lambda: buffer.add(obs, act, rew, obs, nd), 2000) * 1e6
                agent_state = ckpt.capture(agent, (ReplayBuffer,))
                replay_state = buffer.state_dict()
                agent_mb = sum(t.numel() * t.element_size() for _, t in ckpt.tensors_in(agent_state)) / 2**20
                replay_mb = sum(v.numel() * v.element_size() for k, v in replay_state.items()
                                if isinstance(v, torch.Tensor)) / 2**20
                replay_mb += sum(v.numel() * v.element_size()
                                 for v in replay_state["storage"].values()) / 2**20
                replay_mb += sum(v.nbytes for v in replay_state.values() if isinstance(v, np.ndarray)) / 2**20
                store = ckpt.CheckpointStore(root / f"{fill}_{int(compact)}")
                payload = {"agent": agent_state, "replay": replay_state,
                           "rng": ckpt.global_rng_state()}
                record = store.save(payload, fill, {"config": {}})
                tick = time.perf_counter()
                loaded = store.load(store.latest_meta())
                twin = registry.agent_class(args.algo)(obs_dim, act_dim, env.action_space.low,
                                                       env.action_space.high, seeds, hp, "cpu")
                ckpt.restore(twin, loaded["agent"])
                fresh = ReplayBuffer(args.members, obs_dim, act_dim, fill, "cpu", compact=compact)
                fresh.load_state_dict(loaded["replay"])
                load_s = time.perf_counter() - tick
                print(f"{fill:>9} {'compact' if compact else 'plain':>8} "
                      f"{buffer.nbytes() / 2**20:>10.1f} {agent_mb:>9.1f} {replay_mb:>10.1f} "
                      f"{record['bytes'] / 2**20:>8.1f} {record['seconds']:>7.2f} {load_s:>7.2f} "
                      f"{add_us:>7.0f} {sample_us:>10.0f}", flush=True)
                del agent, buffer, twin, fresh, loaded, payload, replay_state
                store.remove()
    finally:
        shutil.rmtree(root, ignore_errors=True)


def partly_filled(args, obs_dim, act_dim, root):
    """File bytes of a buffer of args.capacity slots filled to each fill, as written and as
    written with views whole (ckpt.compact_tensor off), side by side."""
    capacity = int(args.capacity)
    print(f"{'capacity':>9} {'fill':>9} {'file MiB':>9} {'save s':>7} {'views whole MiB':>15} "
          f"{'save s':>7} {'bytes ratio':>11}")
    for fill in map(int, args.fill):
        buffer = ReplayBuffer(args.members, obs_dim, act_dim, capacity, "cpu")
        rng = np.random.default_rng(0)
        obs = rng.standard_normal((args.members, obs_dim), dtype=np.float32)
        act = np.zeros((args.members, act_dim), np.float32)
        rew, nd = np.zeros(args.members, np.float32), np.ones(args.members, np.float32)
        for t in range(fill):
            nxt = rng.standard_normal((args.members, obs_dim), dtype=np.float32)
            buffer.add(obs, act, rew, nxt, nd)
            obs = nxt if (t + 1) % args.episode else rng.standard_normal(
                (args.members, obs_dim), dtype=np.float32)
        sizes = []
        for whole in (False, True):
            store = ckpt.CheckpointStore(root / f"{fill}_{int(whole)}")
            original = ckpt.compact_tensor
            if whole:
                ckpt.compact_tensor = lambda tensor: tensor
            try:
                record = store.save({"replay": buffer.state_dict()}, fill, {})
                sizes.append((record["bytes"], record["seconds"]))
            finally:
                ckpt.compact_tensor = original
            store.remove()
        (ours, ours_s), (whole, whole_s) = sizes
        print(f"{capacity:>9} {fill:>9} {ours / 2**20:>9.1f} {ours_s:>7.2f} {whole / 2**20:>15.1f} "
              f"{whole_s:>7.2f} {whole / ours:>11.1f}", flush=True)


if __name__ == "__main__":
    main()
