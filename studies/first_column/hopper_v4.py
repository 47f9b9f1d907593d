"""Hopper-v4 against Hopper-v5, step by step: what a TD3 run on v4 would test (README, item 12).

The issue asks for TD3 on Hopper-v4 ("Gymnasium's v3 with the new bindings") as the closest cheap
check of the version question. In Gymnasium 1.4 both ids load the same model file (hopper.xml)
with the same frame skip through the same `mujoco` bindings; v5's only change that a learner
sees is the healthy-reward fix (v4 pays `healthy_reward` on the terminating step too). This
script measures the consequence: both envs reset with one seed and driven by one action
sequence, every step's observation, reward and flags compared bit for bit.

    python -m studies.first_column.hopper_v4 [--episodes N]   (writes hopper_v4_vs_v5.csv here)

Policies: uniform random actions (short episodes, many terminations), and a joint-space PD
controller with small uniform noise, which stands for 1000 steps (truncations, long episodes).
"""
from __future__ import annotations

import argparse
import importlib.metadata as md
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
OUT = HERE / "hopper_v4_vs_v5.csv"


def uniform_policy(rng, obs):
    return rng.uniform(-1.0, 1.0, 3)


def pd_policy(rng, obs):
    """Holds the three hinge angles (obs[2:5]) at 0 against their velocities (obs[8:11])."""
    return np.clip(-3.0 * obs[2:5] - 0.3 * obs[8:11] + rng.uniform(-0.1, 0.1, 3), -1.0, 1.0)


POLICIES = {"uniform": uniform_policy, "pd_noise": pd_policy}


def compare(policy: str, episodes: int, seed: int = 0) -> dict:
    """Steps Hopper-v4 and Hopper-v5 side by side for `episodes` episodes (reset seeds
    seed..seed+episodes-1, one action RNG) and says how they differ. Observations and flags are
    compared bit for bit (a NaN or a -0.0 against 0.0 counts as a difference); rewards bit for
    bit on the steps where neither version terminates, and as v4 - v5 where one does. An
    episode ends when either version ends it; each version's ends are counted."""
    from envs.gym_tasks import make_gym

    act = POLICIES[policy]
    v4, v5 = make_gym("Hopper-v4"), make_gym("Hopper-v5")
    rng = np.random.default_rng(seed)
    same_obs = same_flags = same_other_rewards = True
    steps, terminal_diffs, return_diffs, v5_returns = 0, [], [], []
    ends = {"terminated_v4": 0, "terminated_v5": 0, "truncated_v4": 0, "truncated_v5": 0}
    try:
        for episode in range(episodes):
            o4, _ = v4.reset(seed=seed + episode)
            o5, _ = v5.reset(seed=seed + episode)
            same_obs &= o4.tobytes() == o5.tobytes()
            total4 = total5 = 0.0
            while True:
                action = act(rng, o5).astype(np.float32)
                o4, r4, term4, trunc4, _ = v4.step(action)
                o5, r5, term5, trunc5, _ = v5.step(action)
                steps += 1
                total4, total5 = total4 + r4, total5 + r5
                same_obs &= o4.tobytes() == o5.tobytes()
                same_flags &= (term4, trunc4) == (term5, trunc5)
                if term4 or term5:
                    terminal_diffs.append(r4 - r5)
                else:
                    same_other_rewards &= r4 == r5  # False for a NaN as well
                if term4 or trunc4 or term5 or trunc5:
                    for key, flag in (("terminated_v4", term4), ("terminated_v5", term5),
                                      ("truncated_v4", trunc4), ("truncated_v5", trunc5)):
                        ends[key] += int(flag)
                    break
            return_diffs.append(total4 - total5)
            v5_returns.append(total5)
    finally:
        v4.close()
        v5.close()
    terminal = np.array(terminal_diffs) if terminal_diffs else np.array([np.nan])
    return {
        "policy": policy, "episodes": episodes, "reset_seeds": f"{seed}-{seed + episodes - 1}",
        "steps": steps, **ends, "obs_identical": bool(same_obs),
        "flags_identical": bool(same_flags),
        "rewards_identical_other_steps": bool(same_other_rewards),
        # np.min / np.max pass a NaN on, where min() / max() could drop it
        "reward_diff_terminal_min": float(np.min(terminal)),
        "reward_diff_terminal_max": float(np.max(terminal)),
        "return_diff_min": float(np.min(return_diffs)),
        "return_diff_max": float(np.max(return_diffs)),
        "v5_return_mean": float(np.mean(v5_returns)),
        "versions": ";".join(f"{p}=={md.version(p)}" for p in ("gymnasium", "mujoco")),
    }


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--episodes", type=int, default=100,
                        help="episodes per policy (>= 1; default 100)")
    parser.add_argument("--out", type=Path, default=OUT, help="the CSV to write")
    args = parser.parse_args(argv)
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    from analysis.io import write_csv

    frame = pd.DataFrame([compare(policy, args.episodes) for policy in POLICIES])
    write_csv(args.out, frame)
    print(frame.to_string(index=False))


if __name__ == "__main__":
    main()
