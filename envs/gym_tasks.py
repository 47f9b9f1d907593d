"""Gymnasium MuJoCo v5 tasks, BipedalWalker-v3 (Box2D) and the PyBullet locomotion tasks."""

from __future__ import annotations

import contextlib
import warnings

import gymnasium as gym

GYM_TASKS = [
    "HalfCheetah-v5", "Ant-v5", "Hopper-v5", "Walker2d-v5", "Humanoid-v5",
    "BipedalWalker-v3", "InvertedDoublePendulum-v5", "InvertedPendulum-v5",
]
# A version check, not a task of the paper: Hopper-v4 steps v5's simulation (the same model and
# bindings) with v3's reward, which pays the healthy bonus on the terminating step too
# (studies/first_column/hopper_v4.py). Its own suite keeps it out of the Gym suite's claims.
VERSION_CHECK_TASKS = ["Hopper-v4"]
PYBULLET_TASKS = ["HalfCheetahBulletEnv-v0", "AntBulletEnv-v0", "HopperBulletEnv-v0", "Walker2DBulletEnv-v0"]
# The paper's ids (Gym 0.26 + mujoco-py) -> the ids used here.
PAPER_IDS = {
    "HalfCheetah-v3": "HalfCheetah-v5", "Ant-v3": "Ant-v5", "Hopper-v3": "Hopper-v5",
    "Walker2d-v3": "Walker2d-v5", "Humanoid-v3": "Humanoid-v5", "BipedalWalker-v3": "BipedalWalker-v3",
    "InvertedDoublePendulum-v2": "InvertedDoublePendulum-v5", "InvertedPendulum-v2": "InvertedPendulum-v5",
}


@contextlib.contextmanager
def quiet_settotalmass():
    """Drop MuJoCo's `settotalmass` deprecation warning while a model compiles.

    MuJoCo reports warnings through one process-wide callback; by default it prints them and
    appends them to MUJOCO_LOG.TXT. We install a filter for the duration of the block (other
    warnings go to the previous handler, or become Python warnings) and then restore it.
    """
    import mujoco

    prev = mujoco.get_mju_user_warning()

    def handler(msg):
        if "settotalmass" in msg:
            return
        if prev is not None:
            prev(msg)
        else:
            warnings.warn(f"MuJoCo: {msg}", RuntimeWarning, stacklevel=2)

    mujoco.set_mju_user_warning(handler)
    try:
        yield
    finally:
        mujoco.set_mju_user_warning(prev)


def make_gym(task: str) -> gym.Env:
    """A Gymnasium task with its registered defaults (v5 kwargs, TimeLimit)."""
    if task == "BipedalWalker-v3":
        with warnings.catch_warnings():  # Box2D's SWIG bindings warn on import
            warnings.filterwarnings("ignore", category=DeprecationWarning)
            return gym.make(task)
    with quiet_settotalmass(), warnings.catch_warnings():
        # "Hopper-v4 is out of date": the version check runs it on purpose
        warnings.filterwarnings("ignore", message=".*is out of date", category=DeprecationWarning)
        return gym.make(task)


def make_pybullet(task: str) -> gym.Env:
    """A pybullet_envs_gymnasium task on its own headless (DIRECT) physics client.

    pybullet_envs_gymnasium connects lazily on the first reset with ``BulletClient()``, which
    first tries SHARED_MEMORY and so would join any pybullet GUI/server already running on the
    machine. We connect it to a fresh DIRECT client instead, doing what its first reset does.
    """
    import pybullet
    import pybullet_envs_gymnasium  # noqa: F401  (registers the ids)
    from pybullet_utils import bullet_client

    env = gym.make(task)
    base = env.unwrapped
    assert base.physicsClientId < 0, "pybullet_envs_gymnasium connected before the first reset"
    base._p = bullet_client.BulletClient(connection_mode=pybullet.DIRECT)
    base._p.resetSimulation()
    base._p.setPhysicsEngineParameter(deterministicOverlappingPairs=1)
    base.physicsClientId = base._p._client
    base.ownsPhysicsClient = True
    return env
