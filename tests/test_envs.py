"""Tests for envs/: every task makes and steps, seeding, time limits, ToyEnv, reward noise."""

import numpy as np
import pytest

import envs
from envs.wrappers import RewardNoise


def _rollout(env, actions, seed=None):
    """Reset, then step ``actions`` until the episode ends; checks dtypes and shapes on the way."""
    shape = env.observation_space.shape
    obs, _ = env.reset(seed=seed)
    assert obs.dtype == np.float32 and obs.shape == shape
    out = [obs]
    for a in actions:
        obs, reward, terminated, truncated, _ = env.step(a)
        assert obs.dtype == np.float32 and obs.shape == shape
        assert type(reward) is float and type(terminated) is bool and type(truncated) is bool
        out.append(np.append(obs, reward))
        if terminated or truncated:
            break
    return out


# --------------------------------------------------------------------------- registry


def test_registry():
    assert list(envs.SUITES) == ["gym", "gym_v4", "pybullet", "dmc", "toy"]
    assert [len(v) for v in envs.SUITES.values()] == [8, 1, 4, 8, 1]
    assert envs.TASKS == [t for v in envs.SUITES.values() for t in v]
    assert len(set(envs.TASKS)) == len(envs.TASKS) == 22
    for suite, tasks in envs.SUITES.items():
        assert all(envs.suite_of(t) == suite for t in tasks)
    assert envs.max_episode_steps("BipedalWalker-v3") == 1600
    assert envs.max_episode_steps("walker-run", action_repeat=2) == 500
    assert envs.max_episode_steps("ToyEnv") == envs.toy.TOY_EPISODE_STEPS


def test_unknown_task():
    with pytest.raises(ValueError) as err:
        envs.make("Nope-v0", 0)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith("unknown task 'Nope-v0'; known tasks: HalfCheetah-v5, Ant-v5, ")
    assert msg.endswith("hopper-stand, ToyEnv")


# --------------------------------------------------------------------------- every task


@pytest.mark.parametrize("task", envs.TASKS)
def test_make_reset_step_deterministic(task):
    a, b = envs.make(task, 3), envs.make(task, 3)
    obs_space, act_space = a.observation_space, a.action_space
    assert obs_space.dtype == np.float32 and len(obs_space.shape) == 1
    assert act_space.dtype == np.float32 and len(act_space.shape) == 1
    assert np.all(act_space.low < act_space.high)
    if envs.suite_of(task) in (*envs.GYMNASIUM_SUITES, "pybullet"):  # the registered limit
        assert a.spec.max_episode_steps == envs.max_episode_steps(task)

    rng = np.random.default_rng(0)
    actions = rng.uniform(act_space.low, act_space.high, (5,) + act_space.shape).astype(np.float32)
    # same seed -> identical observations and rewards (two fresh envs in one process; the first
    # reset takes the seed given to make)
    ra, rb = _rollout(a, actions), _rollout(b, actions, seed=3)
    assert len(ra) == len(rb) and all(np.array_equal(x, y) for x, y in zip(ra, rb))
    # the seed also seeds the action space
    assert np.array_equal(envs.make(task, 3).action_space.sample(), envs.make(task, 3).action_space.sample())
    if task != "ToyEnv":  # ToyEnv always starts at s = 0
        assert not np.array_equal(envs.make(task, 4).reset()[0], ra[0])
    a.close(), b.close()


# --------------------------------------------------------------------------- suites


def test_mujoco_settotalmass_is_silenced(tmp_path, monkeypatch, capfd):
    monkeypatch.chdir(tmp_path)
    envs.make("HalfCheetah-v5", 0).reset()
    envs.make("cheetah-run", 0).reset()
    out = capfd.readouterr()
    assert "settotalmass" not in out.out + out.err
    assert not (tmp_path / "MUJOCO_LOG.TXT").exists()


def test_halfcheetah_truncates_at_limit():
    for repeat, limit in [(1, 1000), (2, 500)]:
        env = envs.make("HalfCheetah-v5", 0, action_repeat=repeat)
        env.reset()
        for t in range(1, limit + 1):
            _, _, terminated, truncated, _ = env.step(env.action_space.sample())
            assert not terminated and truncated == (t == limit)


def test_hopper_v4_is_v5_but_for_the_terminal_bonus():
    """studies/first_column/README.md item 12: in Gymnasium 1.4 Hopper-v4 and -v5 step the same
    simulation; v4 pays the healthy reward (1) on the terminating step as well."""
    from studies.first_column.hopper_v4 import compare

    falls = compare("uniform", episodes=4)
    stands = compare("pd_noise", episodes=1)
    for row in (falls, stands):
        assert row["obs_identical"] and row["flags_identical"]
        assert row["rewards_identical_other_steps"]
    assert falls["terminated_v4"] == falls["terminated_v5"] == 4 and falls["truncated_v5"] == 0
    assert stands["truncated_v5"] == 1 and stands["terminated_v5"] == 0
    assert stands["steps"] == 1000
    # 1 up to rounding: (forward + 1) - ctrl in v4 against (forward + 0) - ctrl in v5
    for key in ("reward_diff_terminal_min", "reward_diff_terminal_max", "return_diff_min",
                "return_diff_max"):
        assert falls[key] == pytest.approx(1.0, abs=1e-9)
    assert stands["return_diff_min"] == stands["return_diff_max"] == 0.0


class _ScriptedHopper:
    """Stands in for one version in `compare`: an observation per step from `obs_at(t)`, and
    termination at step `ends_at`."""

    def __init__(self, ends_at, obs_at=lambda t: np.zeros(11), reward=1.0):
        self.ends_at, self.obs_at, self.reward, self.t = ends_at, obs_at, reward, 0

    def reset(self, seed=None):
        self.t = 0
        return self.obs_at(0), {}

    def step(self, action):
        self.t += 1
        return self.obs_at(self.t), self.reward, self.t == self.ends_at, False, {}

    def close(self):
        pass


@pytest.mark.parametrize("v4, v5, expect", [
    # v4 ends a step earlier: counted for v4 alone, and its reward is a terminal one
    (_ScriptedHopper(3), _ScriptedHopper(4),
     {"flags_identical": False, "terminated_v4": 1, "terminated_v5": 0, "steps": 3,
      "rewards_identical_other_steps": True, "obs_identical": True}),
    # a NaN observation against a finite one is a difference (max() of |diff| dropped it), and
    # so is -0.0 against 0.0: bit for bit
    (_ScriptedHopper(2, lambda t: np.full(11, np.nan)), _ScriptedHopper(2),
     {"obs_identical": False, "flags_identical": True}),
    (_ScriptedHopper(2, lambda t: np.full(11, -0.0)), _ScriptedHopper(2),
     {"obs_identical": False}),
    (_ScriptedHopper(5, reward=float("nan")), _ScriptedHopper(5),
     {"rewards_identical_other_steps": False}),
])
def test_the_version_comparison_reports_each_kind_of_difference(monkeypatch, v4, v5, expect):
    import envs.gym_tasks
    from studies.first_column.hopper_v4 import compare

    monkeypatch.setattr(envs.gym_tasks, "make_gym", lambda task: v4 if task == "Hopper-v4" else v5)
    row = compare("uniform", episodes=1)
    assert {key: row[key] for key in expect} == expect


def test_pybullet_clients_are_separate_and_headless():
    import pybullet

    actions = np.random.default_rng(1).uniform(-1, 1, (40, 6)).astype(np.float32)
    alone = _rollout(envs.make("HalfCheetahBulletEnv-v0", 7), actions)
    # the same env again, stepped in lock-step with two others in this process
    x, y = envs.make("HalfCheetahBulletEnv-v0", 7), envs.make("HalfCheetahBulletEnv-v0", 8)
    ant = envs.make("AntBulletEnv-v0", 7)
    got = [x.reset()[0]]
    y.reset(), ant.reset()
    assert len({e.unwrapped.physicsClientId for e in (x, y, ant)}) == 3
    for e in (x, y, ant):
        assert e.unwrapped._p.getConnectionInfo()["connectionMethod"] == pybullet.DIRECT
    for a in actions:
        y.step(-a), ant.step(np.resize(a, 8))
        obs, r, terminated, truncated, _ = x.step(a)
        got.append(np.append(obs, r))
        if terminated or truncated:
            break
    assert len(got) == len(alone) and all(np.array_equal(p, q) for p, q in zip(alone, got))
    for e in (x, y, ant):
        e.close()


def test_dmc_truncation_action_repeat_and_reseed():
    one, two = envs.make("reacher-easy", 0), envs.make("reacher-easy", 0, action_repeat=2)
    actions = np.random.default_rng(2).uniform(-1, 1, (1000, 2)).astype(np.float32)
    one.reset(), two.reset()
    r1 = []
    for t, a in enumerate(actions, 1):
        _, r, terminated, truncated, _ = one.step(a)
        r1.append(r)
        assert not terminated and truncated == (t == 1000)
    for t in range(1, 501):  # 1000 env steps = 500 agent steps; rewards summed over repeats
        _, r, terminated, truncated, _ = two.step(actions[2 * t - 2])
        assert not terminated and truncated == (t == 500)
    # with the action held for two env steps the summed reward matches the single-step env
    hold = envs.make("reacher-easy", 0)
    hold.reset()
    single = [hold.step(actions[2 * k])[1] + hold.step(actions[2 * k])[1] for k in range(10)]
    again = envs.make("reacher-easy", 0, action_repeat=2)
    again.reset()
    assert np.allclose(single, [again.step(actions[2 * k])[1] for k in range(10)], rtol=0, atol=1e-12)
    # reset(seed=k) reseeds the task RNG: same start as a fresh env made with seed k
    assert np.array_equal(one.reset(seed=5)[0], envs.make("reacher-easy", 5).reset()[0])
    assert np.array_equal(one.reset(seed=5)[0], one.reset(seed=5)[0])


# --------------------------------------------------------------------------- ToyEnv


def test_toy_reward_by_hand():
    # Hand derivation, sqrt(5 pi) = 3.963327, so the six prefactors 1 / (sigma sqrt(5 pi)) are
    #   sigma = -81: -0.00311498, -27: -0.00934494, 12: +0.0210261, -9: -0.0280348, 81: +0.00311498.
    # x = 0: exponents -0.1 ((0 - beta) / sigma)^2 = 0, -1.3717e-4, -2.7778e-3, -1.1111e-2,
    #   -2.4387e-4, -3.8104e-4 -> terms -0.00311498, -0.00934366, +0.0209678, -0.0277250,
    #   +0.00311422, -0.00311379; sum -0.0192154.
    # x = 2: exponents -6.0966e-5, -1.3717e-4, 0, -1.23457e-3, -6.0966e-5, -1.3717e-4
    #   -> -0.00311479, -0.00934366, +0.0210261, -0.0280002, +0.00311479, -0.00311455; sum -0.0194323.
    # x = 100: exponents -0.152416, -1.34444, -6.6694, -11.616, -0.140466, -0.137555
    #   -> -0.00267461, -0.00243600, +0.0000267, -0.0000003, +0.00270678, -0.00271466; sum -0.0050921.
    xs = np.array([0.0, 2.0, 100.0])
    assert np.allclose(envs.toy_reward(xs), [-0.0192154, -0.0194323, -0.0050921], rtol=0, atol=2e-7)
    # the reward depends on the next state T(s, a) = clip(s + a, 0, 1000); actions clip to [-6, 6]
    env = envs.make("ToyEnv", 0)
    assert env.reset()[0].tolist() == [0.0]
    obs, r, *_ = env.step(np.array([-6.0], np.float32))
    assert obs.tolist() == [0.0] and r == pytest.approx(-0.0192154, abs=2e-7)
    obs, r, *_ = env.step(np.array([2.0], np.float32))
    assert obs.tolist() == [2.0] and r == pytest.approx(-0.0194323, abs=2e-7)
    obs, _, *_ = env.step(np.array([100.0], np.float32))
    assert obs.tolist() == [8.0]
    assert envs.TOY_STATE_RANGE == (0.0, 1000.0)


def test_toy_reward_profile_as_documented():
    # docs/envs.md: as written, R < 0 on all of S, with one minimum near s = 3.56 and rising
    # monotonically from there to its maximum at s = 1000 (|R| < 2e-6 beyond s = 700).
    x = np.linspace(*envs.TOY_STATE_RANGE, 100001)
    r = envs.toy_reward(x)
    assert np.all(r < 0) and x[r.argmax()] == 1000.0 and abs(x[r.argmin()] - 3.56) < 0.01
    assert np.all(np.diff(r[x >= 3.6]) > 0) and np.all(np.abs(r[x >= 700]) < 2e-6)
    # toy_value: discounted return of always moving +6, here summed step by step
    for s0 in (0.0, 500.0, 1000.0):
        s, total = s0, 0.0
        for t in range(3000):
            s = min(s + 6.0, 1000.0)
            total += 0.99**t * float(envs.toy_reward(s))
        assert envs.toy_value(s0) == pytest.approx(total, rel=1e-9, abs=1e-15)


def test_toy_time_limit_and_bounds():
    env = envs.make("ToyEnv", 0)
    limit = envs.max_episode_steps("ToyEnv")
    for _ in range(2):
        env.reset()
        for t in range(1, limit + 1):
            obs, _, terminated, truncated, _ = env.step(np.array([6.0], np.float32))
            assert not terminated and truncated == (t == limit)
        assert obs.tolist() == [1000.0]  # 200 steps of +6 reach the right edge and stay there


# --------------------------------------------------------------------------- reward noise


def _noised_steps(env, n=1000):
    env.reset()
    noised = []
    for t in range(1, n + 1):
        _, r, terminated, truncated, info = env.step(env.action_space.sample())
        if info.get("reward_noise", 0.0) != 0.0:
            noised.append(t)
            assert r == info["reward_clean"] + info["reward_noise"]
        if terminated or truncated:  # ToyEnv: 200-step episodes, the count runs across them
            env.reset()
    return noised


@pytest.mark.parametrize("rate,period", [(0.01, 100), (0.05, 20), (0.1, 10)])
def test_reward_noise_rate(rate, period):
    noised = _noised_steps(envs.make("ToyEnv", 0, reward_noise=rate))
    assert noised == list(range(period, 1001, period))
    assert len(noised) == round(1000 * rate)


def test_reward_noise_off_by_default_and_at_zero():
    def has_noise(env):
        while hasattr(env, "env"):
            if isinstance(env, RewardNoise):
                return True
            env = env.env
        return False

    assert not has_noise(envs.make("ToyEnv", 0)) and not has_noise(envs.make("ToyEnv", 0, reward_noise=0.0))
    assert has_noise(envs.make("ToyEnv", 0, reward_noise=0.01))
    assert _noised_steps(RewardNoise(envs.make("ToyEnv", 0), 0.0)) == []


def test_reward_noise_scale_and_seed():
    def draws(seed):
        env = envs.make("ToyEnv", seed, reward_noise=1.0)
        env.reset()
        return np.array([env.step(np.zeros(1, np.float32))[4]["reward_noise"] for _ in range(2000)])

    d = draws(0)
    assert 0.0095 < d.std() < 0.0105 and abs(d.mean()) < 0.001  # N(0, 0.01^2)
    assert np.array_equal(d, draws(0)) and not np.array_equal(d, draws(1))
