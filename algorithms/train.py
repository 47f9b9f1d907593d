"""The training loop every algorithm shares (the protocol of the paper and sfujim/TD3's main.py).

python -m algorithms.train --algo td3 --task Hopper-v5 --seed 0 1 2 --steps 6000 \
    --set start_steps=1000 eval_every=2000 --out /tmp/r

Uniform random actions for the first start_steps, then the policy plus exploration noise, one
update per environment step; 10 deterministic evaluation episodes at step 0 and every eval_every
steps on a separate env seeded seed + 100. Several seeds train together as the members of one
agent (docs/design.md); each seed gets its own folder DIR/seed{S}/.

Preemption: the loop checkpoints every checkpoint_every steps and, on SIGTERM / SIGINT, at the
next step boundary (then exits 143 / 130) into DIR/checkpoint/seed{S}/ (one folder per seed
group); rerunning the same command resumes from it, bit-identically on CPU. A NaN or inf in a loss stops the run as "diverged"
(exit 3). See docs/checkpoint.md for what is saved, the guarantees and the exit codes; what a
checkpoint holds and the resume are algorithms/resume.py, the stages algorithms/stages.py, so
this file is the loop.
"""
if __name__ == "__main__":  # `python -m algorithms.train`: the command line, algorithms/cli.py,
    # which checks the command before anything imports torch (a bad one answers in 0.25 s, not 2)
    import sys

    from algorithms.cli import main
    sys.exit(main())

import contextlib
import ctypes
import errno
import random
import resource
import signal
import threading
import sys
import time
from importlib import metadata
from pathlib import Path

import numpy as np
import torch

import envs
from algorithms import checkpoint as ckpt
from algorithms import registry, tracking
from algorithms.checkpoint import CheckpointError, TrainingDiverged  # noqa: F401 (re-exported)
from algorithms.io import git_commit
from algorithms.outputs import DiagnosticsMeter, SeedOutput, write_value_profile
from algorithms.progress import Progress
from algorithms.replay import ReplayBuffer
from algorithms.resume import open_checkpoint, paused_state, restore, snapshot  # noqa: F401
from algorithms.run_identity import config_difference, run_config, seed_config  # noqa: F401 (re-exported)
from algorithms.run_guard import RunLock, finished_state, seed_lock_name
from algorithms.stages import stage_error

PACKAGES = ("torch", "numpy", "gymnasium", "mujoco", "box2d", "pybullet", "pybullet_envs_gymnasium",
            "dm_control")
EVAL_SEED_OFFSET = 100  # sfujim/TD3: the evaluation env is seeded seed + 100
# hyperparameters that may differ between a checkpoint and the run resuming it


class TrainingInterrupted(Exception):
    """SIGTERM / SIGINT: the loop checkpointed at a step boundary and stopped."""

    def __init__(self, signum, step, checkpoint_dir):
        self.signum, self.step, self.checkpoint_dir = signum, step, checkpoint_dir
        self.exit_code = 128 + signum
        super().__init__(f"interrupted by {signal.Signals(signum).name} at step {step}; "
                         f"checkpoint saved in {checkpoint_dir} (rerun the same command to resume)")


class GracefulStop:
    """SIGTERM / SIGINT set a flag that the loop reads at each step boundary; a second signal
    stops at once (the previous checkpoint stays intact). Installed only in the main thread;
    the previous handlers come back on exit."""

    SIGNALS = (signal.SIGTERM, signal.SIGINT)

    def __init__(self, enabled=True):
        self.enabled = enabled and threading.current_thread() is threading.main_thread()
        self.signum, self.previous = None, {}

    def handle(self, signum, frame):
        if self.signum is not None:
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise SystemExit(128 + signum)
        self.signum = signum

    def __enter__(self):
        if self.enabled:
            for sig in self.SIGNALS:
                self.previous[sig] = signal.signal(sig, self.handle)
        return self

    def __exit__(self, *exc):
        for sig, handler in self.previous.items():
            signal.signal(sig, handler)
        return False


def pick_device(requested: str = "auto") -> torch.device:
    """CUDA when present, else CPU; `requested` overrides (cpu, cuda, cuda:1, ...)."""
    if requested == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(requested)


def keep_freed_memory():
    """Ask glibc to keep freed blocks instead of returning them to the OS: the update frees and
    re-allocates the same large activations every step, and each return costs page faults
    (measured 1.06-1.09x on EBP, 1.01-1.03x on TD3: studies/performance/overhead_ablation.py --malloc)."""
    try:
        libc = ctypes.CDLL("libc.so.6")
    except OSError:
        return
    libc.mallopt(-3, 1 << 30)  # M_MMAP_THRESHOLD
    libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD


def seed_everything(seed: int):
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def evaluate(agent, eval_envs, seeds, episodes, should_stop=None) -> np.ndarray:
    """`episodes` deterministic episodes per member, all members stepped together; each
    evaluation restarts its env from seed + 100, so every evaluation sees the same start states.
    Returns None when should_stop() turns true (checked every step)."""
    n = len(eval_envs)
    returns = np.zeros((n, episodes))
    done_episodes = np.zeros(n, dtype=int)
    obs = np.stack([env.reset(seed=s + EVAL_SEED_OFFSET)[0] for env, s in zip(eval_envs, seeds)])
    ctx = agent.new_context(n)
    episode_return = np.zeros(n)
    while (done_episodes < episodes).any():
        if should_stop is not None and should_stop():
            return None
        active = done_episodes < episodes
        prev_obs = obs.copy()
        action = agent.act(torch.as_tensor(obs, device=agent.device), ctx).cpu().numpy()
        rewards = np.zeros(n, dtype=np.float32)
        finished = np.zeros(n, dtype=bool)
        for j in np.flatnonzero(active):
            next_obs, reward, terminated, truncated, _ = eval_envs[j].step(action[j])
            rewards[j] = reward
            episode_return[j] += reward
            obs[j] = next_obs
            if terminated or truncated:
                returns[j, done_episodes[j]] = episode_return[j]
                done_episodes[j] += 1
                episode_return[j] = 0.0
                finished[j] = True
                if done_episodes[j] < episodes:
                    obs[j] = eval_envs[j].reset()[0]
        ctx = agent.step_context(ctx, prev_obs, action, rewards)
        if finished.any():
            ctx = agent.reset_context(ctx, torch.as_tensor(finished, device=agent.device))
    return returns


def versions() -> dict:
    out = {"python": sys.version.split()[0]}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = None
    return out


def peak_memory_mb(device):
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    gpu = torch.cuda.max_memory_allocated(device) / 2**20 if device.type == "cuda" else None
    return rss, gpu


def loop_setting(hp, key):
    """A training-loop setting, with the registry default for hp dicts built before it existed."""
    return hp.get(key, registry.LOOP_HYPERPARAMS[key][0])


def nonfinite_members(tensor, members):
    """Indices of the members whose slice of tensor [N, ...] holds a NaN or inf (all if the
    tensor has no member axis)."""
    bad = ~torch.isfinite(tensor.detach())
    if tensor.dim() and tensor.shape[0] == members:
        return [int(j) for j in torch.nonzero(bad.reshape(members, -1).any(dim=1)).flatten()]
    return list(range(members))


def train(algo, task, seeds, hp, out, device="auto", threads=1, progress=True, *, resume=True,
          fresh=False, restart_if_unusable=False, handle_signals=True, callback=None,
          until=None, track=()):
    """Train len(seeds) members of `algo` on `task`; returns the seed folders written.

    resume: continue from out/checkpoint/seed{S} (ckpt.group_folder) when one is there; an
    unusable one (corrupt, truncated, written by another configuration) raises CheckpointError,
    or, with restart_if_unusable, is discarded with a warning and the run starts over; another
    seed group's checkpoint of one of these seeds raises CheckpointError either way. fresh:
    discard those checkpoints (and divergence markers) first. handle_signals: SIGTERM / SIGINT
    checkpoint and raise TrainingInterrupted. callback(step), if given, runs after every step (tests use it to
    interrupt at a given step). Raises TrainingDiverged on a NaN / inf (run.json status
    "diverged"), and again at once on a rerun of the same configuration.
    until: a stage short of the budget hp["steps"]: the run pauses there (run.json status
    "paused", its checkpoint kept) and a later call with a later stage, or none, goes on from it
    exactly as if it had never stopped (docs/checkpoint.md, "Stages").
    track: views of the rows beside the CSVs, "tensorboard" and / or "wandb" (algorithms/
    tracking.py); no part of the run's identity."""
    torch.set_num_threads(threads)
    keep_freed_memory()
    device = pick_device(device)
    seeds = list(seeds)
    for key in ("checkpoint_every", "checkpoint_minutes", "debug_nan_at_step"):
        if loop_setting(hp, key) < 0:
            raise registry.ConfigError(f"bad value {hp[key]} for '{key}': must be >= 0")
    stage = hp["steps"] if until is None else until
    if (problem := stage_error(stage, hp)) is not None:
        raise registry.ConfigError(problem)
    track = tracking.check(track)  # before any work: a missing package is one line
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise NotADirectoryError(errno.ENOTDIR, "--out is a file, not a folder", str(out))
    with contextlib.ExitStack() as locks:  # the first write into out: one process per seed
        locks.enter_context(RunLock(out, shared=True))  # excludes a pre-2026-12-18 process
        for s in seeds:                                # (its exclusive DIR/.lock); other seeds
            locks.enter_context(RunLock(out, seed_lock_name(s)))  # may train beside this one
        if not fresh:
            state, finished = finished_state(out, seeds, lambda record: config_difference(
                seed_config(record), run_config(algo, task, [record.get("seed")], hp)))
            if state == "finished":
                sys.stderr.write(f"{out}: already finished (seeds {', '.join(map(str, seeds))}, "
                                 f"same configuration); nothing to do\n")
                return [out / f"seed{s}" for s in seeds]
            if state == "mixed":
                sys.stderr.write(f"{out}: seed(s) {', '.join(map(str, finished))} already "
                                 f"finished with this configuration; training the others\n")
                seeds = [s for s in seeds if s not in finished]
            paused = paused_state(out, seeds, stage, lambda record: config_difference(
                seed_config(record), run_config(algo, task, [record.get("seed")], hp)))
            if paused is not None:
                sys.stderr.write(f"{out}: already paused at step {paused} (seeds "
                                 f"{', '.join(map(str, seeds))}, same configuration; asked: "
                                 f"{stage}); nothing to do\n")
                return [out / f"seed{s}" for s in seeds]
        return _train_locked(algo, task, seeds, hp, out, device, progress, resume, fresh,
                             restart_if_unusable, handle_signals, callback, stage, track)


def _train_locked(algo, task, seeds, hp, out, device, progress, resume, fresh,
                  restart_if_unusable, handle_signals, callback, stage, track=()):
    config = run_config(algo, task, seeds, hp)
    store, meta, payload, discarded = open_checkpoint(out, seeds, config, resume, fresh,
                                                      restart_if_unusable)
    with GracefulStop(handle_signals) as stop:
        run = _Run(algo, task, seeds, hp, out, device, progress, store, config, stop, callback)
        run.stage = stage
        run.discarded = discarded
        run.track = list(track)
        box = [payload]  # go() drops it once restored: no second copy of the buffer lives on
        del payload
        return run.go(meta, box)


class _Run:
    """The state of one training process, between step boundaries (see train())."""

    def __init__(self, algo, task, seeds, hp, out, device, progress, store, config, stop, callback):
        self.algo, self.task, self.seeds, self.hp, self.out = algo, task, seeds, hp, Path(out)
        self.device, self.store, self.config, self.stop = device, store, config, stop
        self.callback, self.members = callback, len(seeds)
        self.every = loop_setting(hp, "checkpoint_every")
        self.minutes = loop_setting(hp, "checkpoint_minutes")
        self.last_checkpoint = time.monotonic()
        self.nan_step = loop_setting(hp, "debug_nan_at_step")
        seed_everything(seeds[0])
        self.train_envs = [envs.make(task, s, action_repeat=hp["action_repeat"],
                                     reward_noise=hp["reward_noise"]) for s in seeds]
        self.eval_envs = [envs.make(task, s + EVAL_SEED_OFFSET, action_repeat=hp["action_repeat"])
                          for s in seeds]
        space = self.train_envs[0].action_space
        obs_dim, act_dim = self.train_envs[0].observation_space.shape[0], space.shape[0]
        self.agent = registry.agent_class(algo)(obs_dim, act_dim, space.low, space.high, seeds,
                                                hp, device)
        self.steps = self.stage = hp["steps"]  # the budget; stage: where this process stops
        capacity = max(1, min(hp["buffer_size"], self.steps))
        per_member = getattr(self.agent, "PLAIN", None) is not None  # single-seed plug-in
        self.buffer = ReplayBuffer(len(seeds), obs_dim, act_dim, capacity, device, seed=seeds[0],
                                   member_seeds=seeds if per_member else None)
        self.agent.attach_replay(self.buffer)
        self.meter = DiagnosticsMeter()
        self.progress = Progress(f"{algo} {task} seeds {','.join(map(str, seeds))}", self.steps) \
            if progress else None
        self.step, self.updates, self.update_time = 0, 0, 0.0
        self.pending_eval = True  # the evaluation at self.step is still to run
        self.ckpt_info = {"dir": str(store.folder), "every": self.every, "count": 0}
        self.outputs, self.discarded, self.track = [], None, []

    # ---- start ---------------------------------------------------------------------------
    def start_fresh(self):
        for s in self.seeds:
            record = {"algo": self.algo, "task": self.task, "seed": s,
                      "seeds_in_process": self.seeds, "hyperparams": self.hp,
                      "versions": versions(), "git_commit": git_commit(),
                      "device": str(self.device), "torch_threads": torch.get_num_threads(),
                      "status": "running", "steps_done": 0, "wall_s": 0.0, "resumes": []}
            if self.discarded:
                record["discarded_checkpoint"] = self.discarded
            output = SeedOutput(self.out / f"seed{s}", record)
            old = output.folder / "run.json"
            # --fresh over a finished run: its files stay until the first evaluation replaces them
            output.replacing = old.is_file() and '"finished"' in old.read_text()
            if not output.replacing:
                output.write_record()
                output.write_diagnostics()  # an empty diagnostics.csv replaces any stale one
            self.outputs.append(output)
        self.start = time.time()
        for env, s in zip(self.train_envs, self.seeds):
            env.action_space.seed(s)
        self.pre_reset = [{"seed": s} for s in self.seeds]
        self.obs = np.stack([env.reset(seed=s)[0] for env, s in zip(self.train_envs, self.seeds)])
        self.episode_start = np.ones(self.members, dtype=bool)
        self.ctx = self.agent.new_context(self.members)

    def start_from(self, meta, payload):
        restore(self, meta, payload)

    # ---- the loop ------------------------------------------------------------------------
    def go(self, meta, box):
        try:
            return self._go(meta, box)
        except (TrainingInterrupted, TrainingDiverged, CheckpointError, KeyboardInterrupt):
            raise
        except Exception as error:  # noqa: BLE001 (recorded, then raised as it was)
            message = " ".join(f"{type(error).__name__}: {error}".split())
            for output in self.outputs:
                output.write_failure(message)
            if self.progress:
                self.progress.close()
            raise
        finally:
            tracking.stop(self.outputs)

    def _go(self, meta, box):
        payload = box.pop()
        if meta is None:
            self.start_fresh()
        else:
            try:
                self.start_from(meta, payload)
            except (KeyError, TypeError, ValueError, IndexError, AttributeError) as error:
                # a data-only file with the right hash but not this code's structure
                raise CheckpointError(
                    f"checkpoint {meta['path']} does not hold what this code writes "
                    f"({type(error).__name__}: {error}) and was not used{ckpt.FRESH_HINT}") \
                    from None
        del payload
        for output in self.outputs:  # where this process stops, for `make status`'s ETA
            if self.stage < self.steps:
                output.record["until"] = self.stage
            else:
                output.record.pop("until", None)
            if not output.replacing:  # --fresh: the old run stays till its first evaluation
                output.write_record()  # now, not at the next evaluation: a resumed run's ETA too
        tracking.start(self.outputs, self.track)  # the rows held so far, then each new one
        if self.progress:
            self.progress.total = self.stage
            self.progress.note(self.checkpoint_plan())  # on a terminal; logs stay quiet
        if self.pending_eval:
            self.evaluation(self.step)
        hp, device, agent, buffer = self.hp, self.device, self.agent, self.buffer
        train_envs, n = self.train_envs, self.members
        # the first update: after start_steps (the paper), or once the buffer holds a batch
        first_update = hp["start_steps"] if loop_setting(hp, "update_start") == "start_steps" \
            else hp["batch_size"] - 1
        for t in range(self.step, self.stage):
            obs = self.obs
            if t < hp["start_steps"]:
                action = np.stack([env.action_space.sample() for env in train_envs])
            else:
                action = agent.act(torch.as_tensor(obs, device=device), self.ctx,
                                   explore=True).cpu().numpy()
            next_obs, reward = np.empty_like(obs), np.zeros(n, dtype=np.float32)
            not_done, finished = np.ones(n, dtype=np.float32), np.zeros(n, dtype=bool)
            for j, env in enumerate(train_envs):
                next_obs[j], reward[j], terminated, truncated, _ = env.step(action[j])
                not_done[j] = 0.0 if terminated else 1.0  # a time-limit truncation bootstraps
                finished[j] = terminated or truncated
            buffer.add(obs, action, reward, next_obs, not_done)
            self.ctx = agent.step_context(self.ctx, obs, action, reward)
            obs = next_obs
            for j in np.flatnonzero(finished):
                self.pre_reset[j] = ckpt.rng_snapshot(train_envs[j])
                obs[j] = train_envs[j].reset()[0]
            self.obs, self.episode_start = obs, finished
            if finished.any():
                self.ctx = agent.reset_context(self.ctx, torch.as_tensor(finished, device=device))

            if t >= first_update:
                tick = time.perf_counter()
                batch = buffer.sample(hp["batch_size"])
                if t + 1 == self.nan_step:  # test hook: poison member 0's rewards
                    batch["rew"][0] = float("nan")
                self.meter.add(agent.update(batch, t + 1))
                self.update_time += time.perf_counter() - tick
                self.updates += 1
            step = self.step = t + 1
            if step % hp["diag_every"] == 0:
                rows = self.meter.flush()
                for output, row in zip(self.outputs, rows):
                    output.add_diagnostics(step, row)
                self.check_diagnostics(step, rows)
            if step % hp["eval_every"] == 0 or step == self.steps:
                self.pending_eval = True
                self.evaluation(step)
            if self.progress:
                self.progress.update(step)
            if self.callback is not None:
                self.callback(step)
            if self.stop.signum is not None:
                self.interrupt()
            if step < self.stage and (self.every and step % self.every == 0 or self.minutes and
                                      time.monotonic() - self.last_checkpoint >= 60 * self.minutes):
                self.checkpoint()
        self.check_last_interval()
        return self.finish() if self.stage == self.steps else self.pause()

    def checkpoint_plan(self) -> str:
        """The start line: where this process stops and when its first checkpoint comes."""
        when = []
        if self.every:
            when.append(f"step {(self.step // self.every + 1) * self.every}")
        if self.minutes:
            when.append(f"{self.minutes:g} min from now")
        first = " or ".join(when) + ", whichever comes first" if len(when) > 1 else \
            (when[0] if when else "only on SIGTERM / SIGINT")
        stop = f"pauses at step {self.stage} (budget {self.steps})" if self.stage < self.steps \
            else f"runs to step {self.steps}"
        return f"from step {self.step}: {stop}; first checkpoint: {first}"

    def check_last_interval(self):
        """The diagnostics of the last, partial interval (a budget that is no multiple of
        diag_every, or shorter than it) are written and checked like every other interval."""
        if self.meter.counts and any(self.meter.counts.values()):
            rows = self.meter.flush()
            for output, row in zip(self.outputs, rows):
                output.add_diagnostics(self.step, row)
            self.check_diagnostics(self.step, rows, first=self.step - self.step % self.hp[
                "diag_every"] + 1)
        agent_state = ckpt.capture(self.agent, skip_types=(type(self.buffer),))
        bad = ckpt.first_nonfinite(ckpt.tensors_in(agent_state))
        if bad is not None:
            name, tensor = bad
            self.diverge(self.step, name, [self.seeds[j] for j in
                                           nonfinite_members(tensor, self.members)], "final check")

    def pause(self):
        """Stop at the stage: checkpoint (kept: a later call goes on from it), run.json
        "paused"."""
        self.checkpoint()
        rss, gpu = peak_memory_mb(self.device)
        for output in self.outputs:
            output.write_diagnostics()
            output.write_record(status="paused", until=self.stage, steps_done=self.stage,
                                wall_s=time.time() - self.start, updates=self.updates,
                                updates_per_s=self.updates / self.update_time
                                if self.update_time else None,
                                peak_rss_mb=rss, peak_gpu_mb=gpu, checkpoint=self.ckpt_info)
        if self.progress:
            self.progress.close()
        sys.stderr.write(f"paused at step {self.stage} of {self.steps}; the checkpoint in "
                         f"{self.store.folder} continues it\n")
        return [o.folder for o in self.outputs]

    def evaluation(self, step):
        """The evaluation at `step` and the files after it; on a signal, checkpoint and stop."""
        returns = evaluate(self.agent, self.eval_envs, self.seeds, self.hp["eval_episodes"],
                           should_stop=lambda: self.stop.signum is not None)
        if returns is None:
            self.interrupt()
        wall = time.time() - self.start
        for output, member_returns in zip(self.outputs, returns):
            output.add_eval(step, member_returns, wall)
            output.write_diagnostics()
            output.write_record(steps_done=step, wall_s=wall)
            if output.replacing:  # the replaced run's last file goes now
                (output.folder / "value_profile.csv").unlink(missing_ok=True)
                output.replacing = False
        if self.progress:
            self.progress.last_eval = float(returns.mean())
        self.pending_eval = False

    def interrupt(self):
        signum = self.stop.signum
        self.checkpoint()
        for output in self.outputs:
            output.write_record(interrupted={"signal": signal.Signals(signum).name,
                                             "step": self.step,
                                             "at": time.strftime("%Y-%m-%dT%H:%M:%S")})
        if self.progress:
            self.progress.close()
        raise TrainingInterrupted(signum, self.step, self.store.folder)

    def finish(self):
        if self.task == "ToyEnv":
            write_value_profile(self.agent, self.outputs, self.device)
        rss, gpu = peak_memory_mb(self.device)
        keep = loop_setting(self.hp, "keep_checkpoint")
        if keep:
            self.checkpoint()
        for output in self.outputs:
            output.write_diagnostics()
            output.write_record(status="finished", steps_done=self.steps,
                                wall_s=time.time() - self.start, updates=self.updates,
                                updates_per_s=self.updates / self.update_time
                                if self.update_time else None,
                                peak_rss_mb=rss, peak_gpu_mb=gpu, checkpoint=self.ckpt_info)
        if not keep:
            self.store.remove()
        if self.progress:
            self.progress.close()
        return [o.folder for o in self.outputs]

    # ---- checkpoints and divergence --------------------------------------------------------
    def checkpoint(self):
        """Save the process's state at this step boundary (after a check that it is finite)."""
        tick = time.perf_counter()
        agent_state = ckpt.capture(self.agent, skip_types=(ReplayBuffer,))
        named = [(f"diagnostic '{k}' (partial interval)", v) for k, v in self.meter.sums.items()]
        named += ckpt.tensors_in(agent_state)
        bad = ckpt.first_nonfinite(named)
        if bad is not None:
            name, tensor = bad
            self.diverge(self.step, name, [self.seeds[j] for j in
                                           nonfinite_members(tensor, self.members)], "checkpoint")
        payload = snapshot(self, agent_state)
        info = dict(self.ckpt_info)
        info.update(count=info["count"] + 1, last_step=self.step)
        payload["checkpoint_info"] = info
        record = self.store.save(payload, self.step, {"config": self.config})
        seconds = time.perf_counter() - tick
        info.update(last_bytes=record["bytes"], last_write_s=round(seconds, 3),
                    replay_bytes_in_memory=self.buffer.nbytes())
        self.ckpt_info = info
        self.last_checkpoint = time.monotonic()
        for output in self.outputs:
            output.write_record(checkpoint=info)

    def check_diagnostics(self, step, rows, first=None):
        bad = [(key, self.seeds[j]) for j, row in enumerate(rows) for key, value in row.items()
               if not np.isfinite(value)]
        if bad:
            quantity = bad[0][0]
            seeds = sorted({s for key, s in bad if key == quantity})
            self.diverge(step, f"diagnostic '{quantity}' (mean over steps "
                               f"{first or step - self.hp['diag_every'] + 1}-{step})", seeds,
                         "diagnostics")

    def diverge(self, step, quantity, seeds, source):
        last = self.ckpt_info.get("last_step")
        message = (f"diverged at step {step}: {quantity} is not finite for seed(s) "
                   f"{', '.join(map(str, seeds))}; last good checkpoint: "
                   + (f"step {last} in {self.store.folder}" if last is not None else "none"))
        info = {"step": step, "quantity": quantity, "seeds": seeds, "detected_by": source,
                "last_checkpoint_step": last, "message": message}
        wall = time.time() - self.start
        for output in self.outputs:
            output.write_diagnostics()
            output.write_record(status="diverged", divergence=info, steps_done=step, wall_s=wall,
                                checkpoint=self.ckpt_info)
        self.store.mark_diverged({**info, "config": self.config})
        if self.progress:
            self.progress.close()
        raise TrainingDiverged(message, info)
