"""``envs.make(task, seed)`` for every task of the paper, ToyEnv and the Hopper-v4 version check.
See docs/envs.md."""

from __future__ import annotations

import math

import gymnasium as gym

from .dmc import DMC_EPISODE_STEPS, DMC_TASKS, DMCEnv
from .gym_tasks import (GYM_TASKS, PAPER_IDS, PYBULLET_TASKS, VERSION_CHECK_TASKS, make_gym,
                        make_pybullet)
from .toy import (TOY_EPISODE_STEPS, TOY_STATE_RANGE, ToyEnv, toy_policy_value, toy_reward,
                  toy_transition, toy_value)
from .wrappers import ActionRepeat, Canonical, RewardNoise, SeedOnFirstReset

SUITES = {"gym": GYM_TASKS, "gym_v4": VERSION_CHECK_TASKS, "pybullet": PYBULLET_TASKS,
          "dmc": DMC_TASKS, "toy": ["ToyEnv"]}
TASKS = [task for tasks in SUITES.values() for task in tasks]
GYMNASIUM_SUITES = ("gym", "gym_v4")  # the suites envs.gym_tasks.make_gym makes
_GYM_LIMITS = {"BipedalWalker-v3": 1600}  # all other Gymnasium and PyBullet tasks: 1000

__all__ = [
    "make", "TASKS", "SUITES", "GYMNASIUM_SUITES", "PAPER_IDS", "suite_of", "max_episode_steps", "toy_reward", "toy_value",
    "toy_policy_value", "toy_transition",
    "TOY_STATE_RANGE", "ToyEnv", "DMCEnv", "RewardNoise", "ActionRepeat",
]


def suite_of(task: str) -> str:
    for suite, tasks in SUITES.items():
        if task in tasks:
            return suite
    raise ValueError(f"unknown task {task!r}; known tasks: {', '.join(TASKS)}")


def max_episode_steps(task: str, action_repeat: int = 1) -> int:
    """Agent steps until the time limit truncates an episode (environment steps / repeat)."""
    suite = suite_of(task)
    limit = {"dmc": DMC_EPISODE_STEPS, "toy": TOY_EPISODE_STEPS}.get(suite, _GYM_LIMITS.get(task, 1000))
    return math.ceil(limit / action_repeat)


def make(task: str, seed: int, *, action_repeat: int = 1, reward_noise: float = 0.0) -> gym.Env:
    """An env for ``task`` with float32 observations, a float32 Box action space and the task's
    time limit (truncation). ``seed`` seeds the first reset and the action space.
    ``reward_noise`` > 0 wraps it in ``RewardNoise`` (training envs only)."""
    suite = suite_of(task)
    if suite in GYMNASIUM_SUITES:
        env = Canonical(make_gym(task))
    elif suite == "pybullet":
        env = Canonical(make_pybullet(task))
    elif suite == "dmc":
        env = DMCEnv(task, seed)
    else:
        env = gym.wrappers.TimeLimit(ToyEnv(), TOY_EPISODE_STEPS)
    if action_repeat != 1:
        env = ActionRepeat(env, action_repeat)
    if reward_noise:
        env = RewardNoise(env, reward_noise, seed=seed)
    return SeedOnFirstReset(env, seed)
