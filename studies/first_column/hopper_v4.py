"""Hopper-v4 against Hopper-v5, step by step: what a TD3 run on v4 would test (README, item 12).

The issue asks for TD3 on Hopper-v4 ("Gymnasium's v3 with the new bindings") as the closest cheap
check of the version question. In Gymnasium 1.4 both ids load the same model file (hopper.xml)
with the same frame skip through the same `mujoco` bindings; v5's only change that a learner
sees is the healthy-reward fix (v4 pays `healthy_reward` on the terminating step too). This
script measures that instead of reading it from the source: both envs reset with one seed and
driven by one action sequence, every step's observation, reward and flags compared exactly.

    python -m studies.first_column.hopper_v4 [--episodes N]   (writes hopper_v4_vs_v5.csv here)

Policies: uniform random actions (short episodes, many terminations), and a joint-space PD
controller with small uniform noise, which stands for 1000 steps (truncations, long episodes).
"""
from __future__ import annotations

import argparse
import importlib.metadata as md
import warnings
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
OUT = HERE / "hopper_v4_vs_v5.csv"
HEALTHY_REWARD = 1.0  # Hopper's default healthy_reward (both versions)


def uniform_policy(rng, obs):
    return rng.uniform(-1.0, 1.0, 3)


def pd_policy(rng, obs):
    """Holds the three hinge angles (obs[2:5]) at 0 against their velocities (obs[8:11])."""
    return np.clip(-3.0 * obs[2:5] - 0.3 * obs[8:11] + rng.uniform(-0.1, 0.1, 3), -1.0, 1.0)


POLICIES = {"uniform": uniform_policy, "pd_noise": pd_policy}


def compare(policy: str, episodes: int, seed: int = 0) -> dict:
    """Steps Hopper-v4 and Hopper-v5 side by side for `episodes` episodes (reset seeds
    seed..seed+episodes-1, one action RNG): how they differ, per step and per episode."""
    from envs.gym_tasks import make_gym

    act = POLICIES[policy]
    with warnings.catch_warnings():  # "Hopper-v4 is out of date": known, and the point here
        warnings.filterwarnings("ignore", category=DeprecationWarning)
        v4 = make_gym("Hopper-v4")
    v5 = make_gym("Hopper-v5")
    rng = np.random.default_rng(seed)
    obs_diff, flags_equal, steps = 0.0, True, 0
    other_reward_diff, terminal_diffs = 0.0, []
    returns4, returns5, terminated_eps, truncated_eps = [], [], 0, 0
    for episode in range(episodes):
        o4, _ = v4.reset(seed=seed + episode)
        o5, _ = v5.reset(seed=seed + episode)
        obs_diff = max(obs_diff, float(np.max(np.abs(o4 - o5))))
        total4 = total5 = 0.0
        while True:
            action = act(rng, o5).astype(np.float32)
            o4, r4, term4, trunc4, _ = v4.step(action)
            o5, r5, term5, trunc5, _ = v5.step(action)
            steps += 1
            total4, total5 = total4 + r4, total5 + r5
            obs_diff = max(obs_diff, float(np.max(np.abs(o4 - o5))))
            flags_equal &= (term4 == term5) and (trunc4 == trunc5)
            if term5:
                terminal_diffs.append(r4 - r5)
            else:
                other_reward_diff = max(other_reward_diff, abs(r4 - r5))
            if term4 or trunc4 or term5 or trunc5:
                terminated_eps += int(term5)
                truncated_eps += int(trunc5 and not term5)
                break
        returns4.append(total4)
        returns5.append(total5)
    v4.close()
    v5.close()
    return_diff = np.array(returns4) - np.array(returns5)
    return {
        "policy": policy, "episodes": episodes, "reset_seeds": f"{seed}-{seed + episodes - 1}",
        "steps": steps, "terminated": terminated_eps, "truncated": truncated_eps,
        "obs_max_abs_diff": obs_diff, "flags_equal": bool(flags_equal),
        "reward_max_abs_diff_other_steps": other_reward_diff,
        "reward_diff_terminal_min": min(terminal_diffs, default=np.nan),
        "reward_diff_terminal_max": max(terminal_diffs, default=np.nan),
        "return_diff_min": float(return_diff.min()), "return_diff_max": float(return_diff.max()),
        "v5_return_mean": float(np.mean(returns5)),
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
