"""ToyEnv from the paper's Methods section, implemented exactly as written.

S = [0, 1000], A = [-6, 6], T(s, a) = s + a (clipped to S), and the reward depends on the next
state only: R(s, a) = sum over (beta, sigma) in Theta of u(T(s, a), beta, sigma) with
u(x, beta, sigma) = 1 / (sigma * sqrt(5 pi)) * exp(-0.1 * ((x - beta) / sigma) ** 2).

The paper gives no start state and no episode length; we start every episode at s = 0 and run a
fixed 200 steps (no termination; truncation at the limit). See docs/envs.md.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np

TOY_STATE_RANGE = (0.0, 1000.0)
TOY_ACTION_RANGE = (-6.0, 6.0)
# (beta, sigma) pairs, as printed in the paper.
TOY_THETA = ((0.0, -81.0), (1.0, -27.0), (2.0, 12.0), (3.0, -9.0), (4.0, 81.0), (5.0, -81.0))
TOY_START_STATE = 0.0
TOY_EPISODE_STEPS = 200


def toy_reward(next_state):
    """R as a function of the next state T(s, a); vectorised over any array shape (float64)."""
    x = np.asarray(next_state, dtype=np.float64)
    total = np.zeros_like(x)
    for beta, sigma in TOY_THETA:
        total += np.exp(-0.1 * ((x - beta) / sigma) ** 2) / (sigma * np.sqrt(5.0 * np.pi))
    return total


def toy_transition(state, action):
    """T(s, a) = s + a with a clipped to A and the result to S; vectorised (float64)."""
    a = np.clip(np.asarray(action, dtype=np.float64), *TOY_ACTION_RANGE)
    return np.clip(np.asarray(state, dtype=np.float64) + a, *TOY_STATE_RANGE)


# Rollout horizon of toy_policy_value: the neglected tail is below gamma^T * max|R| / (1 - gamma)
# = 0.99^1000 * 0.03 * 100 ~ 1e-4, far below the value estimates' errors.
TOY_ROLLOUT_STEPS = 1000


def toy_policy_value(policy, states, gamma: float = 0.99, steps: int = TOY_ROLLOUT_STEPS):
    """The true discounted value V_pi(s) of a deterministic policy from each state: one rollout
    per state (ToyEnv is deterministic, so one rollout is the Monte-Carlo estimate), over
    `steps` steps with no time limit (training bootstraps through truncations, so this is what
    Q(s, pi(s)) estimates). policy: states [..., P] float64 -> actions of the same shape."""
    x = np.asarray(states, dtype=np.float64)
    value, discount = np.zeros_like(x), 1.0
    for _ in range(steps):
        x = toy_transition(x, policy(x))
        value += discount * toy_reward(x)
        discount *= gamma
    return value


def toy_value(states, gamma: float = 0.99):
    """Discounted value of the optimal policy, always a = +6 (checked by value iteration on a
    0.5 grid, see docs/envs.md), from each state, over an infinite horizon (training bootstraps
    through time-limit truncations, so this is what Q(s, pi(s)) estimates)."""
    lo, hi = TOY_STATE_RANGE
    x = np.clip(np.asarray(states, dtype=np.float64), lo, hi)
    value, discount = np.zeros_like(x), 1.0
    for _ in range(int(np.ceil((hi - lo) / TOY_ACTION_RANGE[1]))):  # every state reaches hi
        x = np.minimum(x + TOY_ACTION_RANGE[1], hi)
        value += discount * toy_reward(x)
        discount *= gamma
    return value + discount * toy_reward(hi) / (1.0 - gamma)


class ToyEnv(gym.Env):
    """One-dimensional ToyEnv; the observation is the raw state ``[s]`` (float32)."""

    metadata = {"render_modes": []}

    def __init__(self, start_state: float = TOY_START_STATE):
        lo, hi = TOY_STATE_RANGE
        self.observation_space = gym.spaces.Box(lo, hi, (1,), np.float32)
        self.action_space = gym.spaces.Box(*TOY_ACTION_RANGE, (1,), np.float32)
        self.start_state = float(start_state)
        self._s = self.start_state

    def _obs(self):
        return np.array([self._s], dtype=np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self._s = self.start_state
        return self._obs(), {}

    def step(self, action):
        self._s = float(toy_transition(self._s, np.asarray(action, dtype=np.float64).reshape(-1)[0]))
        return self._obs(), float(toy_reward(self._s)), False, False, {}
