"""Reference scores for normalised (rliable) aggregates: per task a `min_score` (0 after
normalisation) and a `max_score` (1 after normalisation). The choice and the sources are in
docs/analysis.md; tables/paper/reference_scores.csv is written by `build_reference_scores`.

- Gym: min = the mean return of a uniform-random policy on the task we run (-v5), measured by
  `measure_random_policy_scores` (tables/paper/random_policy_scores.csv); max = the paper's best
  2M-step mean over its eight algorithms (Table tab:mojoco_res, tables/paper/gym_results.csv).
- Gym v4 (the version check, Hopper-v4): min = its measured uniform-random policy; max = that of
  the Gym task it stands beside (Hopper-v5: both are the paper's Hopper-v3 row).
- PyBullet: min = measured uniform-random policy; max = TD3's score in rl-baselines3-zoo's
  benchmark.md (the paper has no PyBullet table; TD3 is the algorithm EBP builds on).
- DMControl: min 0, max 1000 (every dm_control suite reward is in [0, 1] and an episode is 1000
  environment steps).
- ToyEnv: [H * min R, H * max R] over S, R the reward of the paper's formula (envs.toy_reward)
  and H the episode length (envs.TOY_EPISODE_STEPS), i.e. the returns of staying at the worst
  or the best state for the whole episode (bounds, not achievable scores).
"""
from __future__ import annotations

import re

import numpy as np
import pandas as pd

from .io import write_csv
from .names import PAPER_ROW_ALIASES, PAPER_TASK_IDS

REFERENCE_COLUMNS = ["suite", "task", "min_score", "max_score", "min_source", "max_source"]

# rl-baselines3-zoo, benchmark.md (commit 0088472b8cb622732bdbc4aa3d0d0abde86c67ed), rows
# "td3 | <task> | mean_reward": one trained agent (1M steps), deterministic evaluation.
ZOO_COMMIT = "0088472b8cb622732bdbc4aa3d0d0abde86c67ed"
ZOO_TD3_BULLET = {
    "HalfCheetahBulletEnv-v0": 2821.641,
    "AntBulletEnv-v0": 3300.026,
    "HopperBulletEnv-v0": 2681.609,
    "Walker2DBulletEnv-v0": 2213.672,
}
DMC_RANGE = (0.0, 1000.0)
TOY_GRID_POINTS = 100_001  # S = [0, 1000] sampled every 0.01


def task_key(task: str) -> str:
    """A loose key to match task ids written differently: lower case, '_' -> '-', and a
    'dm_control/' or 'dmc:' prefix dropped together with a version suffix
    ('dm_control/cartpole-swingup-v0' -> 'cartpole-swingup'). Exact ids are tried first."""
    key = str(task).strip().lower().replace("_", "-")
    stripped = re.sub(r"^(dm-control/|dmc[:/])", "", key)
    if stripped != key:
        key = re.sub(r"-v\d+$", "", stripped)
    return key


def measure_random_policy_scores(tasks, out_path, episodes: int = 10, seed: int = 0):
    """Mean and std of `episodes` returns of a uniform-random policy per task, with envs.make
    (the exact environments the runs use); writes out_path (CSV) and returns the frame."""
    import importlib.metadata as md

    import envs

    rows = []
    for task in tasks:
        env = envs.make(task, seed)
        env.action_space.seed(seed)
        returns = []
        for _ in range(episodes):
            env.reset()
            total, done = 0.0, False
            while not done:
                _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
                total += float(reward)
                done = terminated or truncated
            returns.append(total)
        env.close()
        rows.append({"suite": envs.suite_of(task), "task": task, "episodes": episodes,
                     "seed": seed, "mean": float(np.mean(returns)),
                     "std": float(np.std(returns))})
    versions = ";".join(f"{p}=={md.version(p)}" for p in
                        ("gymnasium", "mujoco", "box2d", "pybullet", "dm_control"))
    frame = pd.DataFrame(rows)
    frame["versions"] = versions
    write_csv(out_path, frame)
    return frame


def toy_reward_bounds(reward_fn, state_range, points: int = TOY_GRID_POINTS):
    """(min, max) of reward_fn over an even grid of the state range."""
    grid = np.linspace(state_range[0], state_range[1], points)
    values = np.asarray(reward_fn(grid), dtype=np.float64)
    return float(values.min()), float(values.max())


def build_reference_scores(gym_results, random_scores, out_path, include_toy: bool = True):
    """Assemble reference_scores.csv (columns REFERENCE_COLUMNS) from the paper's Gym table,
    the measured random-policy scores and the sources above; returns the frame."""
    paper = pd.read_csv(gym_results) if not isinstance(gym_results, pd.DataFrame) else gym_results
    rand = pd.read_csv(random_scores) if not isinstance(random_scores, pd.DataFrame) \
        else random_scores
    rand_by_task = rand.set_index("task")
    rows = []

    def random_min(task):
        r = rand_by_task.loc[task]
        return float(r["mean"]), (f"uniform-random policy, mean of {int(r['episodes'])} episodes "
                                  f"(seed {int(r['seed'])}), measured with envs.make; "
                                  f"tables/paper/random_policy_scores.csv")

    final = paper[(paper["step"] == paper["step"].max())
                  & paper["task"].isin(set(PAPER_TASK_IDS.values()))]  # not the aliases' copies
    for task, group in final.groupby("task", sort=False):
        best = group.loc[group["mean"].idxmax()]
        lo, lo_src = random_min(task)
        rows.append({"suite": "gym", "task": task, "min_score": lo,
                     "max_score": float(best["mean"]), "min_source": lo_src,
                     "max_source": f"paper Table tab:mojoco_res, best {int(best['step'])}-step "
                                   f"mean ({best['algo']} on {best['task_paper_id']})"})
    for task, score in ZOO_TD3_BULLET.items():
        lo, lo_src = random_min(task)
        rows.append({"suite": "pybullet", "task": task, "min_score": lo, "max_score": score,
                     "min_source": lo_src,
                     "max_source": f"rl-baselines3-zoo benchmark.md (commit {ZOO_COMMIT[:8]}), "
                                   f"td3 mean_reward"})
    from_dmc = "dm_control suite: reward in [0, 1] per step, 1000 steps per episode"
    import envs as _envs  # the DMC task list and ToyEnv's reward live with the environments

    for task in _envs.SUITES["dmc"]:
        rows.append({"suite": "dmc", "task": task, "min_score": DMC_RANGE[0],
                     "max_score": DMC_RANGE[1], "min_source": from_dmc, "max_source": from_dmc})
    if include_toy:
        lo, hi = toy_reward_bounds(_envs.toy_reward, _envs.TOY_STATE_RANGE)
        steps = _envs.max_episode_steps("ToyEnv")
        src = (f"{steps} steps x {{}} of the paper's ToyEnv reward R over S (envs.toy_reward "
               f"on {TOY_GRID_POINTS} grid points)")
        rows.append({"suite": "toy", "task": "ToyEnv", "min_score": steps * lo,
                     "max_score": steps * hi, "min_source": src.format("min"),
                     "max_source": src.format("max")})
    # the version check (Hopper-v4): its own random policy, the max of the task it stands beside
    gym_rows = {row["task"]: row for row in rows if row["suite"] == "gym"}
    for alias, ours in PAPER_ROW_ALIASES.items():
        if ours in gym_rows:
            lo, lo_src = random_min(alias)
            rows.append({"suite": _envs.suite_of(alias), "task": alias, "min_score": lo,
                         "max_score": gym_rows[ours]["max_score"], "min_source": lo_src,
                         "max_source": gym_rows[ours]["max_source"]})
    frame = pd.DataFrame(rows, columns=REFERENCE_COLUMNS)
    write_csv(out_path, frame)
    return frame


def load_reference_scores(path) -> pd.DataFrame:
    frame = pd.read_csv(path) if not isinstance(path, pd.DataFrame) else path
    missing = [c for c in ("task", "min_score", "max_score") if c not in frame.columns]
    if missing:
        raise ValueError(f"{path}: reference scores lack column(s) {', '.join(missing)}")
    return frame


def reference_for(task: str, reference: pd.DataFrame):
    """(min_score, max_score) of a task: exact id first, then the loose task_key; None if
    the table has no row for it."""
    exact = reference[reference["task"] == task]
    if exact.empty:
        keys = reference["task"].map(task_key)
        exact = reference[keys == task_key(task)]
    if exact.empty:
        return None
    row = exact.iloc[0]
    return float(row["min_score"]), float(row["max_score"])
