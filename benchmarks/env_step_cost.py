"""Environment-step cost per suite, the cost of our wrappers, and both next to the update cost,
all in ONE run (interleaved blocks, medians of CPU time, one thread).

    python benchmarks/env_step_cost.py [--repeats 9] [--block 500] [--tasks HalfCheetah-v5 ...]

Per task, three ways to step the same simulator with the same random actions:
  core       the bare simulator: env.unwrapped.step (Gymnasium / PyBullet), dm_control's
             Environment.step (DMC), ToyEnv.step
  raw        what one would use without this suite: gym.make(task) with Gymnasium's own wrappers
             (TimeLimit, OrderEnforcing, PassiveEnvChecker); for PyBullet with the headless
             DIRECT client that envs.gym_tasks.make_pybullet sets up; dm_control's Environment for
             DMC; TimeLimit(ToyEnv) for ToyEnv
  envs.make  ours: envs.make(task, seed) (Canonical float32 observations, SeedOnFirstReset;
             DMCEnv's adapter for DMC)
  proposed   envs.make with the changes we recommend for envs/ (proposed_make below)
overhead = (envs.make - raw) / raw; the requirement is < 5 %. Resets are excluded from the times.
The agent side of a training step is printed next to it: one TD3 / EBP update (N = 1, paper
widths) and one exploring `agent.act` on a single observation.
"""
import argparse
import json
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from benchmarks import harness  # noqa: E402
from benchmarks.harness import median  # noqa: E402

DEFAULT_TASKS = ["HalfCheetah-v5", "HalfCheetahBulletEnv-v0", "cheetah-run", "ToyEnv"]


class Stepper:
    """Steps one env with pre-drawn actions; `run(k)` = k steps (resets excluded from `spent`)."""

    def __init__(self, name, step, reset, done, actions):
        self.name, self._step, self._reset, self._done, self.actions = name, step, reset, done, actions
        self.i, self.reset_cpu, self.sync = 0, 0.0, None
        self._reset()

    def run(self, k):
        for _ in range(k):
            out = self._step(self.actions[self.i % len(self.actions)])
            self.i += 1
            if self._done(out):
                t0 = time.thread_time()
                self._reset()
                self.reset_cpu += time.thread_time() - t0


def gym_done(out):
    return out[2] or out[3]


def steppers_for(task, actions_n=4096, seed=0):
    import gymnasium as gym

    import envs
    from envs.gym_tasks import make_gym, make_pybullet
    from envs.toy import TOY_EPISODE_STEPS, ToyEnv

    ours = envs.make(task, seed)
    space = ours.action_space
    rng = np.random.default_rng(seed)
    actions = rng.uniform(space.low, space.high, size=(actions_n, space.shape[0])).astype(np.float32)
    suite = envs.suite_of(task)
    out = []
    if suite in (*envs.GYMNASIUM_SUITES, "pybullet"):
        maker = make_gym if suite in envs.GYMNASIUM_SUITES else make_pybullet
        raw = maker(task)
        core = maker(task)
        base = core.unwrapped
        # the bare simulator has no time limit: reset it ourselves every max_episode_steps
        limit = envs.max_episode_steps(task)
        count = {"t": 0}

        def core_step(a):
            count["t"] += 1
            return base.step(a)

        def core_done(o):
            return o[2] or count["t"] >= limit

        def core_reset():
            count["t"] = 0
            core.reset(seed=seed)

        out.append(Stepper("core", core_step, core_reset, core_done, actions))
        out.append(Stepper("raw", raw.step, lambda: raw.reset(seed=seed), gym_done, actions))
    elif suite == "dmc":
        from envs.dmc import _suite
        domain, name = task.split("-", 1)
        dm = _suite().load(domain, name, task_kwargs={"random": seed},
                           environment_kwargs={"flat_observation": True})
        dm64 = actions.astype(np.float64)
        out.append(Stepper("core", dm.step, dm.reset, lambda ts: ts.last(), dm64))
    else:
        core = ToyEnv()
        raw = gym.wrappers.TimeLimit(ToyEnv(), TOY_EPISODE_STEPS)
        count = {"t": 0}

        def core_step(a):
            count["t"] += 1
            return core.step(a)

        def core_reset():
            count["t"] = 0
            core.reset(seed=seed)

        out.append(Stepper("core", core_step, core_reset,
                           lambda o: o[2] or count["t"] >= TOY_EPISODE_STEPS, actions))
        out.append(Stepper("raw", raw.step, lambda: raw.reset(seed=seed), gym_done, actions))
    out.append(Stepper("envs.make", ours.step, lambda: ours.reset(), gym_done, actions))
    proposed = proposed_make(task, seed)
    if proposed is not None:
        out.append(Stepper("proposed", proposed.step, lambda: proposed.reset(), gym_done, actions))
    for s in out:
        s.name = f"{task} | {s.name}"
    return out


def replay_candidate(capacity=1_000_000, fill=50_000, batch=256):
    """The training loop's replay work per step (N = 1, HalfCheetah shapes): one add of the
    step's transition and one sample of a batch, on a buffer of the paper's capacity."""
    from algorithms.replay import ReplayBuffer
    buffer = ReplayBuffer(1, harness.OBS_DIM, harness.ACT_DIM, capacity, "cpu")
    rng = np.random.default_rng(0)
    obs = rng.standard_normal((1, harness.OBS_DIM)).astype(np.float32)
    state = {"obs": obs, "t": 0}

    def add_one():
        nxt = rng.standard_normal((1, harness.OBS_DIM)).astype(np.float32)
        act = rng.uniform(-1, 1, (1, harness.ACT_DIM)).astype(np.float32)
        buffer.add(state["obs"], act, np.zeros(1, np.float32), nxt, np.ones(1, np.float32))
        state["t"] += 1
        # an episode ends every 1000 steps: the next stored obs is a fresh reset
        state["obs"] = rng.standard_normal((1, harness.OBS_DIM)).astype(np.float32) \
            if state["t"] % 1000 == 0 else nxt

    for _ in range(fill):
        add_one()

    def run(k):
        for _ in range(k):
            add_one()
            buffer.sample(batch)

    return harness.Candidate("replay add + sample(256), N=1", run)


def fast_dmc_class():
    """DMCEnv with the recommended step (see proposed_make)."""
    from envs.dmc import DMCEnv

    class FastDMCEnv(DMCEnv):
        def __init__(self, name, seed=None):
            super().__init__(name, seed)
            self.setup()

        def setup(self):
            self._low64, self._high64 = self._low.astype(np.float64), self._high.astype(np.float64)
            model = self._env.physics.model
            self._clamped = bool(model.actuator_ctrllimited.all()) and np.array_equal(
                model.actuator_ctrlrange, np.stack([self._low64, self._high64], axis=1))

        def step(self, action):
            if self._clamped:  # MuJoCo clamps ctrl to ctrlrange itself
                action = np.asarray(action, dtype=np.float64)
            else:
                action = np.minimum(np.maximum(action, self._low64), self._high64)
            ts = self._env.step(action)
            last = ts.last()
            terminated = bool(last and ts.discount == 0.0)
            obs = ts.observation["observations"].astype(np.float32)
            return obs, float(ts.reward or 0.0), terminated, bool(last and not terminated), {}

    return FastDMCEnv


def proposed_make(task, seed):
    """What we recommend for envs/ (not applied there; envs/ is not ours): the same env with
    SeedOnFirstReset out of the step path (its step bound to the inner env's), and for DMC an
    adapter step without np.clip where MuJoCo already clamps every control to its ctrlrange
    (actuator_ctrllimited, true for all eight DMC tasks; else np.minimum/np.maximum against
    float64 bounds, same values as np.clip at a third of its cost) and one ts.last()."""
    import envs
    from envs.wrappers import SeedOnFirstReset

    suite = envs.suite_of(task)
    if suite == "dmc":
        env = SeedOnFirstReset(fast_dmc_class()(task, seed), seed)
    elif suite in (*envs.GYMNASIUM_SUITES, "pybullet"):
        env = envs.make(task, seed)
    else:
        return None
    env.step = env.env.step  # SeedOnFirstReset only acts on reset
    return env


def wrapper_cost(task, rounds=7, n=20000, seed=0):
    """Our wrappers' own cost per step, without the simulator's noise: the same wrapper stacks
    around a stub that returns one fixed transition of the task (its real observation, float64
    as the simulator gives it). Returns {stack: microseconds per step beyond the stub's}."""
    import gymnasium as gym

    import envs
    from envs.dmc import DMCEnv
    from envs.wrappers import Canonical, SeedOnFirstReset

    real = envs.make(task, seed)
    obs, _ = real.reset()
    action = real.action_space.sample()
    suite = envs.suite_of(task)
    stacks = {}
    if suite in (*envs.GYMNASIUM_SUITES, "pybullet", "toy"):
        inner = real.env if suite == "toy" else real.env.env  # below our wrappers
        obs64 = np.asarray(obs, dtype=np.float64)

        class Stub(gym.Env):
            observation_space, action_space = inner.observation_space, inner.action_space

            def step(self, a):
                return obs64, 0.5, False, False, {}

            def reset(self, *, seed=None, options=None):
                return obs64, {}

        stub = Stub()
        stacks["stub"] = stub
        ours = (lambda e: e) if suite == "toy" else Canonical  # ToyEnv: SeedOnFirstReset only
        stacks["envs.make"] = SeedOnFirstReset(ours(stub), seed)
        fast = SeedOnFirstReset(ours(stub), seed)
        fast.step = fast.env.step
        stacks["proposed"] = fast
    elif suite == "dmc":
        dm = real.unwrapped._env
        ts = dm.step(np.asarray(action, dtype=np.float64))

        class DMStub:
            physics = dm.physics

            def step(self, a):
                return ts

        def with_stub(cls):
            env = cls.__new__(cls)
            env.__dict__.update(real.unwrapped.__dict__)
            env._env = DMStub()
            if hasattr(cls, "setup"):
                cls.setup(env)
            return env

        stacks["stub"] = DMStub()
        stacks["envs.make"] = SeedOnFirstReset(with_stub(DMCEnv), seed)
        fast = SeedOnFirstReset(with_stub(fast_dmc_class()), seed)
        fast.step = fast.env.step
        stacks["proposed"] = fast
    samples = {k: [] for k in stacks}
    for _ in range(rounds):
        for name, env in stacks.items():
            step = env.step
            t0 = time.thread_time()
            for _ in range(n):
                step(action)
            samples[name].append((time.thread_time() - t0) / n)
    base = median(samples["stub"])
    return {k: 1e6 * (median(v) - base) for k, v in samples.items() if k != "stub"}


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=DEFAULT_TASKS)
    parser.add_argument("--repeats", type=int, default=9)
    parser.add_argument("--block", type=int, default=500, help="env steps per timed turn")
    parser.add_argument("--update-block", type=int, default=10)
    parser.add_argument("--no-updates", action="store_true")
    parser.add_argument("--json")
    args = parser.parse_args(argv)
    harness.single_thread()
    warnings.filterwarnings("ignore")
    print(harness.environment_line())

    import torch
    candidates, blocks = [], {}
    for task in args.tasks:
        for s in steppers_for(task):
            candidates.append(s)
            blocks[s.name] = args.block
    if not args.no_updates:
        for algo in ("td3", "ebp"):
            try:
                cand, agent, _ = harness.agent_candidate(algo, 1, name=f"update {algo}")
            except Exception as error:  # noqa: BLE001
                print(f"skipped update {algo}: {error}")
                continue
            candidates.append(cand)
            blocks[cand.name] = args.update_block
            if algo == "td3":
                obs = torch.randn(1, harness.OBS_DIM)
                act = harness.Candidate("act td3 (explore, 1 obs)",
                                        lambda k, a=agent: [a.act(obs, explore=True) for _ in range(k)])
                candidates.append(act)
                blocks[act.name] = args.block
        candidates.append(replay_candidate())
        blocks[candidates[-1].name] = args.block
    times = harness.interleaved(candidates, args.repeats, blocks, warmup=20)
    # resets happened inside the timed blocks: spread their CPU time out of the step medians
    for s in candidates:
        if isinstance(s, Stepper) and s.i:
            per_step_reset = s.reset_cpu / s.i
            times[s.name]["cpu"] = [t - per_step_reset for t in times[s.name]["cpu"]]

    med = {name: median(t["cpu"]) for name, t in times.items()}
    td3 = med.get("update td3")
    print(f"\n{args.repeats} repetitions x {args.block} env steps, interleaved, medians of CPU time; "
          f"resets excluded\n")
    print("| task | suite | core us/step | raw us/step | envs.make us/step | wrapper overhead vs raw "
          "(per-repetition range) | proposed overhead vs raw | envs.make vs core | env step / TD3 update |")
    print("|---|---|---|---|---|---|---|---|---|")
    import envs
    results = {}
    for task in args.tasks:
        core = med.get(f"{task} | core")
        raw = med.get(f"{task} | raw", core)  # DMC: dm_control's Environment is the raw env
        ours = med[f"{task} | envs.make"]
        pairs = sorted((o - r) / r for o, r in zip(times[f"{task} | envs.make"]["cpu"],
                                                    times[f"{task} | raw" if f"{task} | raw" in times
                                                          else f"{task} | core"]["cpu"]))
        over = (ours - raw) / raw
        prop = med.get(f"{task} | proposed")
        results[task] = {"core_us": core * 1e6, "raw_us": raw * 1e6, "ours_us": ours * 1e6,
                         "overhead": over, "overhead_per_repetition": pairs,
                         "proposed_us": prop * 1e6 if prop else None,
                         "proposed_overhead": (prop - raw) / raw if prop else None,
                         "over_td3_update": ours / td3 if td3 else None}
        prop_txt = f"{100 * (prop - raw) / raw:+.1f} %" if prop else "-"
        print(f"| {task} | {envs.suite_of(task)} | {core * 1e6:.1f} | "
              f"{'=core' if f'{task} | raw' not in med else f'{raw * 1e6:.1f}'} | {ours * 1e6:.1f} "
              f"| {100 * over:+.1f} % ({100 * pairs[0]:+.1f} to {100 * pairs[-1]:+.1f}) "
              f"| {prop_txt} | {100 * (ours - core) / core:+.1f} % "
              f"| {100 * ours / td3 if td3 else float('nan'):.1f} % |")
    print("\nOur wrappers' own cost, measured directly (the same stacks around a stub that returns "
          "a fixed transition; medians of 7 x 20000 steps):\n")
    print("| task | envs.make wrappers us/step | % of the core step | proposed us/step | % of the core step |")
    print("|---|---|---|---|---|")
    for task in args.tasks:
        cost = wrapper_cost(task)
        if not cost:
            continue
        core = results[task]["core_us"]
        results[task]["wrapper_us"] = cost["envs.make"]
        results[task]["proposed_wrapper_us"] = cost["proposed"]
        print(f"| {task} | {cost['envs.make']:.2f} | {100 * cost['envs.make'] / core:.1f} % "
              f"| {cost['proposed']:.2f} | {100 * cost['proposed'] / core:.1f} % |")
    print()
    for name in ("update td3", "update ebp", "act td3 (explore, 1 obs)",
                 "replay add + sample(256), N=1"):
        if name in med:
            print(f"{name}: {med[name] * 1e3:.3f} ms")
            results[name] = med[name]
    if args.json:
        Path(args.json).write_text(json.dumps({"environment": harness.environment_line(),
                                               "results": results}, indent=1))


if __name__ == "__main__":
    main()
