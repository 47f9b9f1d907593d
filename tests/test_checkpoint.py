"""Preemption-safe training: checkpoints, exact resume, no lost or duplicated rows, corrupt
checkpoints, divergence. docs/checkpoint.md describes what is promised."""
import csv
import json
import random
import signal
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch

import envs
from algorithms import checkpoint as ckpt
from algorithms import cli, registry
from algorithms import train as train_module
from algorithms.checkpoint import CheckpointError
from algorithms.cli import main
from algorithms.replay import ReplayBuffer
from algorithms.train import TrainingDiverged, TrainingInterrupted, train
from tests import warm_fork
from tests.helpers import make_agent, random_batch, small_hp

SMALL = {"ebp": {"cvae_hidden": 16}, "ebp_ddpg": {"cvae_hidden": 16},
         "alh": {"hypothesis_dim": 8, "memory_hidden": 16},
         # the compiled search holds no state (tests/test_alh_nnpg.py compares it with the eager
         # one and compiles it there)
         "nnpg": {"nn_compile": False}}


def available(algo):
    try:
        registry.agent_class(algo)
        return True
    except ImportError:
        return False


def rows_of(path, drop=("wall_s",)):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return [{k: v for k, v in r.items() if k not in drop} for r in rows]


def ckpt_steps(out):
    """The checkpoint steps under out/checkpoint/ (every seed group's folder)."""
    return sorted(int(m.group(1)) for p in Path(out).glob("checkpoint/*/*")
                  if (m := ckpt.NAME.match(p.name)))


def interrupt_at(step_to_stop, sig=signal.SIGTERM):
    def callback(step):
        if step == step_to_stop:
            signal.raise_signal(sig)
    return callback


def assert_same_results(ref, out, seeds):
    for s in seeds:
        assert rows_of(ref / f"seed{s}" / "eval.csv") == rows_of(out / f"seed{s}" / "eval.csv")
        assert rows_of(ref / f"seed{s}" / "diagnostics.csv", ()) == \
            rows_of(out / f"seed{s}" / "diagnostics.csv", ())


# ---- real processes killed with SIGKILL / SIGTERM at random moments ------------------------------
CLI_RUNS = {  # kills: the signals sent, one process each, before the run is let finish
    "td3": dict(steps=800, kills=[signal.SIGKILL, signal.SIGTERM, signal.SIGKILL],
                sets={"hidden": 16, "batch_size": 16}),
    "ebp": dict(steps=600, kills=[signal.SIGTERM, signal.SIGKILL],
                sets={"hidden": 16, "batch_size": 16, "cvae_hidden": 16}),
}
LOOP_SETS = {"start_steps": 200, "eval_every": 200, "eval_episodes": 1, "diag_every": 100,
             "checkpoint_every": 200}  # 200 = ToyEnv's episode: checkpoints at episode ends


def cli_args(algo, out):
    run = CLI_RUNS[algo]
    sets = {**run["sets"], **LOOP_SETS}
    return [sys.executable, "-m", "algorithms.train", "--algo", algo, "--task", "ToyEnv",
            "--seed", "0", "1", "--steps", str(run["steps"]), "--out", str(out),
            "--set", *[f"{k}={v}" for k, v in sets.items()]]


@pytest.mark.parametrize("algo", ["td3", "ebp"])
def test_killed_and_resumed_processes_write_the_uninterrupted_csvs(tmp_path, algo):
    if not available(algo):
        pytest.skip(f"{algo} is not implemented yet")
    run = CLI_RUNS[algo]
    hp = registry.resolve(algo, {**run["sets"], **LOOP_SETS, "steps": run["steps"]})
    ref = tmp_path / "ref"
    train(algo, "ToyEnv", [0, 1], hp, ref, progress=False)
    ref_eval = rows_of(ref / "seed0" / "eval.csv")
    out, rng = tmp_path / "run", random.Random(7)
    for sig in run["kills"]:
        seen = max(ckpt_steps(out), default=-1)
        proc = warm_fork.Forked(cli_args(algo, out))
        deadline = time.time() + 60
        while max(ckpt_steps(out), default=-1) <= seen and proc.poll() is None:
            assert time.time() < deadline, "no new checkpoint within 60 s"
            time.sleep(0.02)
        time.sleep(rng.uniform(0.0, 0.3))  # anywhere: mid-step, mid-eval, mid-checkpoint
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        if proc.returncode == 0:
            break  # finished before the signal came
        if sig == signal.SIGTERM:
            assert proc.returncode == 143, err
            assert "checkpoint saved" in err.strip().splitlines()[-1]
        else:
            assert proc.returncode == -signal.SIGKILL
        # whatever the kill left behind is a prefix of the uninterrupted run's rows
        written = rows_of(out / "seed0" / "eval.csv")
        assert written == ref_eval[:len(written)]
    done = warm_fork.run(cli_args(algo, out), timeout=120)
    assert done.returncode == 0, done.stderr
    assert_same_results(ref, out, [0, 1])
    steps = [int(r["step"]) for r in rows_of(out / "seed1" / "eval.csv")]
    assert steps == list(range(0, run["steps"] + 1, 200))  # no duplicate, no missing row
    record = json.loads((out / "seed0" / "run.json").read_text())
    assert record["status"] == "finished" and len(record["resumes"]) >= 1
    assert all(r["exact"] and not r["episode_restarted"] for r in record["resumes"])
    assert record["checkpoint"]["last_bytes"] > 0
    assert not list((out / "checkpoint").iterdir())  # its group folder removed when it finished


# ---- in-process interruptions --------------------------------------------------------------------
def toy_hp(algo, steps=800, **overrides):
    settings = {"start_steps": 200, "eval_every": 200, "eval_episodes": 1, "diag_every": 100,
                "checkpoint_every": 200, **SMALL.get(algo, {}), **overrides}
    return small_hp(algo, steps=steps, **settings)


def test_mid_episode_sigterm_resumes_exactly_on_mujoco_with_terminations(tmp_path):
    hp = small_hp("td3", steps=300, start_steps=100, eval_every=100, eval_episodes=1,
                  diag_every=50, checkpoint_every=0)
    ref, out = tmp_path / "ref", tmp_path / "run"
    train("td3", "Hopper-v5", [0, 1], hp, ref, progress=False)
    for stop in (77, 222):  # mid-episode; checkpoint_every=0: only the signal checkpoints
        with pytest.raises(TrainingInterrupted) as info:
            train("td3", "Hopper-v5", [0, 1], hp, out, progress=False, callback=interrupt_at(stop))
        assert info.value.step == stop and info.value.exit_code == 143
    train("td3", "Hopper-v5", [0, 1], hp, out, progress=False)
    assert_same_results(ref, out, [0, 1])
    resumes = json.loads((out / "seed1" / "run.json").read_text())["resumes"]
    assert [r["step"] for r in resumes] == [77, 222] and all(r["exact"] for r in resumes)


def test_signal_during_an_evaluation_reruns_it_on_resume(tmp_path, monkeypatch):
    hp = toy_hp("td3", steps=600)
    ref, out = tmp_path / "ref", tmp_path / "run"
    train("td3", "ToyEnv", [0], hp, ref, progress=False)
    original, calls = train_module.evaluate, []

    def evaluate(agent, eval_envs, seeds, episodes, should_stop=None):
        calls.append(1)
        if len(calls) == 3:  # the evaluation at step 400
            signal.raise_signal(signal.SIGINT)
        return original(agent, eval_envs, seeds, episodes, should_stop)

    monkeypatch.setattr(train_module, "evaluate", evaluate)
    with pytest.raises(TrainingInterrupted) as info:
        train("td3", "ToyEnv", [0], hp, out, progress=False)
    assert info.value.step == 400 and info.value.exit_code == 130
    assert [int(r["step"]) for r in rows_of(out / "seed0" / "eval.csv")] == [0, 200]
    monkeypatch.setattr(train_module, "evaluate", original)
    train("td3", "ToyEnv", [0], hp, out, progress=False)
    assert_same_results(ref, out, [0])
    assert json.loads((out / "seed0" / "run.json").read_text())["resumes"][0]["pending_eval"]


def test_rows_written_after_the_checkpoint_are_dropped_on_resume(tmp_path):
    hp = toy_hp("td3", steps=800, checkpoint_every=400)
    out = tmp_path / "run"
    with pytest.raises(TrainingInterrupted):  # the signal's checkpoint at 600 ...
        train("td3", "ToyEnv", [0], hp, out, progress=False, callback=interrupt_at(600))
    store = ckpt.CheckpointStore(ckpt.group_folder(out, [0]))
    # ... is replaced by the older one at 400, as if the kill had come before the 600 one
    rows_at_600 = rows_of(out / "seed0" / "eval.csv")
    assert [int(r["step"]) for r in rows_at_600] == [0, 200, 400, 600]
    ref = tmp_path / "ref"
    with pytest.raises(TrainingInterrupted):
        train("td3", "ToyEnv", [0], hp, ref, progress=False, callback=interrupt_at(400))
    for p in store.folder.iterdir():
        p.unlink()
    for p in ckpt.group_folder(ref, [0]).iterdir():
        (store.folder / p.name).write_bytes(p.read_bytes())
    train("td3", "ToyEnv", [0], hp, out, progress=False)
    steps = [int(r["step"]) for r in rows_of(out / "seed0" / "eval.csv")]
    assert steps == [0, 200, 400, 600, 800]
    diag = [int(r["step"]) for r in rows_of(out / "seed0" / "diagnostics.csv")]
    assert diag == sorted(set(diag)) == list(range(300, 801, 100))


def test_keep_checkpoint_keeps_the_final_one(tmp_path):
    train("td3", "ToyEnv", [0], toy_hp("td3", steps=400, keep_checkpoint=True), tmp_path,
          progress=False)
    assert ckpt_steps(tmp_path) == [400]


# ---- corrupt checkpoints, other configurations ---------------------------------------------------
def interrupted_run(out, algo="td3", stop=300, **overrides):
    hp = toy_hp(algo, steps=400, **overrides)
    with pytest.raises(TrainingInterrupted):
        train(algo, "ToyEnv", [0], hp, out, progress=False, callback=interrupt_at(stop))
    return hp, ckpt.group_folder(out, [0]) / f"ckpt-{stop:012d}.pt"


@pytest.mark.parametrize("damage, word", [("flip", "corrupt"), ("truncate", "truncated"),
                                          ("record", "unreadable")])
def test_a_damaged_checkpoint_is_reported_in_one_line_and_not_loaded(tmp_path, damage, word):
    hp, path = interrupted_run(tmp_path)
    data = bytearray(path.read_bytes())
    if damage == "flip":
        data[len(data) // 2] ^= 0xFF
        path.write_bytes(bytes(data))
    elif damage == "truncate":
        path.write_bytes(bytes(data[:len(data) // 3]))
    else:
        path.with_suffix(".json").write_text('{"step": 3')
    with pytest.raises(CheckpointError, match=word) as info:
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)
    assert "\n" not in str(info.value) and "not loaded" in str(info.value)


def test_cli_refuses_a_corrupt_checkpoint_and_fresh_starts_over(tmp_path, capsys):
    _, path = interrupted_run(tmp_path)
    data = bytearray(path.read_bytes())
    data[100] ^= 0x01
    path.write_bytes(bytes(data))
    args = ["--algo", "td3", "--task", "ToyEnv", "--seed", "0", "--steps", "400", "--out",
            str(tmp_path), "--set", *[f"{k}={v}" for k, v in
                                      {"hidden": 16, "batch_size": 8, **LOOP_SETS}.items()]]
    with pytest.raises(SystemExit) as code:
        main(args)
    assert code.value.code == cli.EXIT_CHECKPOINT
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "corrupt" in err[0] and "--fresh" in err[0]
    main(args + ["--restart-if-unusable"])  # explicit: discard it with a warning, start over
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("warning:") and "starting over" in err[0]
    record = json.loads((tmp_path / "seed0" / "run.json").read_text())
    assert record["status"] == "finished" and record["resumes"] == []
    assert "corrupt" in record["discarded_checkpoint"]
    again = tmp_path / "again"  # (tmp_path now holds a finished run: a rerun is a no-op)
    _, path = interrupted_run(again)
    args[args.index("--out") + 1] = str(again)
    main(args + ["--fresh"])  # --fresh discards even a good one
    record = json.loads((again / "seed0" / "run.json").read_text())
    assert record["status"] == "finished" and record["resumes"] == []


def test_another_configuration_is_refused_in_one_line(tmp_path):
    hp, _ = interrupted_run(tmp_path)
    with pytest.raises(CheckpointError, match="hyperparameter 'tau' is 0.005 there, 0.01 now"):
        train("td3", "ToyEnv", [0], {**hp, "tau": 0.01}, tmp_path, progress=False)
    with pytest.raises(CheckpointError, match=r"divergence record of seed\(s\) \[0\], which "
                                              r"this process \(seeds \[0, 1\]\) would train"):
        train("td3", "ToyEnv", [0, 1], hp, tmp_path, progress=False)
    # operational settings may change: checkpoint_every
    train("td3", "ToyEnv", [0], {**hp, "checkpoint_every": 0}, tmp_path, progress=False)


def test_a_kill_while_writing_a_checkpoint_leaves_the_previous_one(tmp_path, monkeypatch):
    hp = toy_hp("td3", steps=300, start_steps=100, eval_every=100, diag_every=50,
                checkpoint_every=100)
    calls = []

    def digest(path, chunk=1 << 22):
        calls.append(path)
        if len(calls) == 2:  # the second checkpoint (step 200): killed after torch.save
            raise KeyboardInterrupt
        return original(path, chunk)

    original = ckpt.file_digest
    monkeypatch.setattr(ckpt, "file_digest", digest)
    with pytest.raises(KeyboardInterrupt):
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)
    monkeypatch.setattr(ckpt, "file_digest", original)
    assert ckpt_steps(tmp_path) == [100]
    assert sorted(p.name for p in ckpt.group_folder(tmp_path, [0]).iterdir()) == \
        ["ckpt-000000000100.json", "ckpt-000000000100.pt"]  # no temporary left
    ref = tmp_path / "ref"
    train("td3", "ToyEnv", [0], hp, ref, progress=False)
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)
    assert_same_results(ref, tmp_path, [0])


# ---- divergence ---------------------------------------------------------------------------------
def test_a_nan_in_a_loss_stops_the_run_as_diverged(tmp_path, capsys):
    hp = toy_hp("td3", steps=800, checkpoint_every=200, debug_nan_at_step=450)
    with pytest.raises(TrainingDiverged) as info:
        train("td3", "ToyEnv", [0, 1], hp, tmp_path, progress=False)
    message = str(info.value)
    assert "\n" not in message and "step 500" in message and "seed(s) 0" in message
    for s in (0, 1):
        record = json.loads((tmp_path / f"seed{s}" / "run.json").read_text())
        assert record["status"] == "diverged"
        assert record["divergence"]["step"] == 500 and record["divergence"]["seeds"] == [0]
        assert "critic_loss" in record["divergence"]["quantity"]
    assert ckpt_steps(tmp_path) == [400]  # the last good checkpoint is kept
    # rerunning reports the divergence again without training; the CLI exits 3
    args = ["--algo", "td3", "--task", "ToyEnv", "--seed", "0", "1", "--steps", "800", "--out",
            str(tmp_path), "--set", *[f"{k}={v}" for k, v in
                                      {"hidden": 16, "batch_size": 8, **LOOP_SETS,
                                       "debug_nan_at_step": 450}.items()]]
    with pytest.raises(SystemExit) as code:
        main(args)
    assert code.value.code == cli.EXIT_DIVERGED
    assert "diverged at step 500" in capsys.readouterr().err
    with pytest.raises(SystemExit) as code:
        main(args + ["--diverged-ok"])
    assert code.value.code == 0


def test_nan_parameters_are_caught_at_checkpoint_time(tmp_path):
    def poison(step):
        if step == 400:  # a NaN weight after the diagnostics flush, before the checkpoint
            with torch.no_grad():
                run_agent[0].actor.net.layers[0].weight[1, 0, 0] = float("nan")

    run_agent = []
    original = train_module._Run.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        run_agent.append(self.agent)

    hp = toy_hp("td3", steps=800)
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(train_module._Run, "__init__", init)
        with pytest.raises(TrainingDiverged, match="seed\\(s\\) 1") as info:
            train("td3", "ToyEnv", [0, 1], hp, tmp_path, progress=False, callback=poison)
    assert info.value.info["detected_by"] == "checkpoint" and ckpt_steps(tmp_path) == [200]


# ---- generic state capture: every algorithm -------------------------------------------------------
def updated_agent(algo, transitions, updates):
    """A two-member agent of `algo` (small widths) with a replay buffer of `transitions` random
    transitions attached, after `updates` updates on random batches: (agent, buffer)."""
    agent = make_agent(algo, [0, 1], **SMALL.get(algo, {}))
    buffer = ReplayBuffer(2, agent.obs_dim, agent.act_dim, transitions, "cpu")
    for i in range(transitions):
        b = random_batch(2, 1, agent.obs_dim, agent.act_dim, seed=100 + i)
        buffer.add(b["obs"][:, 0], b["act"][:, 0], b["rew"][:, 0, 0], b["next_obs"][:, 0],
                   b["not_done"][:, 0, 0])
    agent.attach_replay(buffer)
    for u in range(updates):
        agent.update(random_batch(2, 8, agent.obs_dim, agent.act_dim, seed=u), step=u + 1)
    return agent, buffer


@pytest.mark.parametrize("algo", list(registry.ALGORITHMS))
def test_agent_state_round_trip_continues_identically(algo, tmp_path):
    if not available(algo):
        pytest.skip(f"{algo} is not implemented yet")
    extra = SMALL.get(algo, {})
    agent, buffer = updated_agent(algo, transitions=64, updates=3)
    torch.save(ckpt.capture(agent, (ReplayBuffer,)), tmp_path / "agent.pt")
    rng = torch.get_rng_state()
    twin = make_agent(algo, [0, 1], **extra)  # fresh weights, then the saved state
    twin.attach_replay(buffer)
    ckpt.restore(twin, torch.load(tmp_path / "agent.pt", weights_only=False))
    outs = []
    for a in (agent, twin):
        torch.set_rng_state(rng)
        diags = [a.update(random_batch(2, 8, a.obs_dim, a.act_dim, seed=10 + u), step=4 + u)
                 for u in range(3)]
        ctx = a.new_context(2)
        act = a.act(torch.ones(2, a.obs_dim), ctx)
        outs.append((diags, act, [t.detach().clone() for _, t in ckpt.tensors_in(
            ckpt.capture(a, (ReplayBuffer,)))]))
    (d1, a1, p1), (d2, a2, p2) = outs
    assert torch.equal(a1, a2)
    for x, y in zip(d1, d2):
        assert x.keys() == y.keys() and all(torch.equal(x[k], y[k]) for k in x)
    assert len(p1) == len(p2) and all(torch.equal(x, y) for x, y in zip(p1, p2))


def test_capture_skips_code_and_recurses_into_helpers():
    class Helper:
        def __init__(self):
            self.count, self.table = 3, torch.arange(4.0)

    agent = make_agent("td3", [0])
    agent.helper, agent.noise = Helper(), lambda *s: torch.zeros(s)
    agent.extra = [torch.ones(2), {"k": 5}]
    state = ckpt.capture(agent, (ReplayBuffer,))
    assert "noise" not in state and state["helper"].kind == "object"
    twin = make_agent("td3", [0])
    twin.helper, twin.extra = Helper(), None
    twin.helper.count, twin.helper.table = 0, torch.zeros(4)
    table = twin.helper.table
    ckpt.restore(twin, state)
    assert twin.helper.count == 3 and twin.helper.table is table and torch.equal(table, torch.arange(4.0))
    assert torch.equal(twin.extra[0], torch.ones(2)) and twin.extra[1] == {"k": 5}


# ---- environments ---------------------------------------------------------------------------------
def mid_episode(task, steps, total):
    """The task's env (reward noise on) after `steps` of `total` sampled actions: (env, actions,
    last observation)."""
    env = envs.make(task, 0, reward_noise=0.1)
    env.reset(seed=0)
    actions = [env.action_space.sample() for _ in range(total)]
    for a in actions[:steps]:
        obs = env.step(a)[0]
    return env, actions, obs


@pytest.mark.parametrize("task", ["ToyEnv", "Hopper-v5", "Ant-v5", "cheetah-run", "reacher-easy"])
def test_env_state_restores_mid_episode_exactly(task):
    env, actions, obs = mid_episode(task, 50, 150)
    state = ckpt.env_state(env)
    expected = [env.step(a)[:4] for a in actions[50:]]
    fresh = envs.make(task, 0, reward_noise=0.1)
    obs2, how = ckpt.restore_env(fresh, state, obs, False, None)
    assert how == "restored" and np.array_equal(obs2, obs)
    got = [fresh.step(a)[:4] for a in actions[50:]]
    for e, g in zip(expected, got):
        assert np.array_equal(e[0], g[0]) and e[1:] == g[1:]
    assert np.array_equal(env.action_space.sample(), fresh.action_space.sample())


def test_non_restorable_env_replays_the_reset_at_an_episode_boundary():
    env = envs.make("BipedalWalker-v3", 0)
    env.reset(seed=0)
    while True:
        _, _, terminated, truncated, _ = env.step(env.action_space.sample())
        if terminated or truncated:
            break
    pre = ckpt.rng_snapshot(env)
    obs = env.reset()[0]
    state = ckpt.env_state(env)
    assert state["kind"] is None
    obs2, how = ckpt.restore_env(envs.make("BipedalWalker-v3", 0), state, obs, True, pre)
    assert how == "replayed" and np.array_equal(obs, obs2)
    _, how = ckpt.restore_env(envs.make("BipedalWalker-v3", 0), state, obs, False, pre)
    assert how == "restarted"


# ---- the replay buffer: each observation once ------------------------------------------------------
@pytest.mark.parametrize("capacity", [1, 2, 7, 64])
def test_compact_buffer_samples_exactly_what_the_plain_one_does(capacity):
    rng = np.random.default_rng(capacity)
    n, d, a = 3, 4, 2
    plain = ReplayBuffer(n, d, a, capacity, "cpu", seed=1, compact=False)
    compact = ReplayBuffer(n, d, a, capacity, "cpu", seed=1)
    obs = rng.normal(size=(n, d)).astype(np.float32)
    for t in range(300):
        act, rew = rng.normal(size=(n, a)).astype(np.float32), rng.normal(size=n).astype(np.float32)
        nxt, nd = rng.normal(size=(n, d)).astype(np.float32), (rng.random(n) > 0.1).astype(np.float32)
        plain.add(obs, act, rew, nxt, nd)
        compact.add(obs, act, rew, nxt, nd)
        ends = rng.random(n) < 0.3  # per-member episode ends, some members in lockstep
        obs = nxt.copy()
        obs[ends] = rng.normal(size=(int(ends.sum()), d)).astype(np.float32)
        if t == 150:  # a checkpoint round trip in the middle
            state = compact.state_dict()
            compact = ReplayBuffer(n, d, a, capacity, "cpu", seed=5)
            compact.load_state_dict(state)
            plain_state = plain.state_dict()
            plain = ReplayBuffer(n, d, a, capacity, "cpu", seed=5, compact=False)
            plain.load_state_dict(plain_state)
        every = torch.arange(plain.size).expand(n, -1)
        for batch_p, batch_c in ((plain.sample(16), compact.sample(16)),
                                 (plain.gather(every), compact.gather(every))):
            assert list(batch_p) == list(batch_c)
            for key in batch_p:
                assert torch.equal(batch_p[key], batch_c[key]), (t, key)
    assert compact.storage["act"].shape == (n, capacity, a)
    assert torch.equal(compact.recent_actions(5), plain.recent_actions(5))


@pytest.mark.parametrize("task", ["ToyEnv", "InvertedPendulum-v5"])  # truncations, terminations
def test_training_with_the_compact_buffer_equals_the_plain_one(tmp_path, monkeypatch, task):
    hp = small_hp("td3", steps=500, start_steps=100, eval_every=250, eval_episodes=1,
                  diag_every=50, checkpoint_every=0)
    train("td3", task, [0, 1], hp, tmp_path / "compact", progress=False)
    plain = lambda *args, **kwargs: ReplayBuffer(*args, **kwargs, compact=False)  # noqa: E731
    monkeypatch.setattr(train_module, "ReplayBuffer", plain)
    train("td3", task, [0, 1], hp, tmp_path / "plain", progress=False)
    assert_same_results(tmp_path / "plain", tmp_path / "compact", [0, 1])


def test_add_copies_its_inputs():
    buffer = ReplayBuffer(1, 2, 1, 8, "cpu")
    obs, nxt = np.zeros((1, 2), np.float32), np.ones((1, 2), np.float32)
    buffer.add(obs, np.zeros((1, 1)), np.zeros(1), nxt, np.ones(1))
    nxt[:] = 7.0  # the loop reuses the array for the reset observation
    buffer.add(nxt, np.zeros((1, 1)), np.zeros(1), nxt, np.ones(1))
    assert torch.equal(buffer.gather(torch.tensor([[0]]))["next_obs"], torch.ones(1, 1, 2))


def test_compact_buffer_saves_most_of_the_next_observations():
    plain = ReplayBuffer(1, 17, 6, 10_000, "cpu", compact=False)
    compact = ReplayBuffer(1, 17, 6, 10_000, "cpu")
    assert compact.nbytes() < 0.66 * plain.nbytes()  # HalfCheetah: 26 of 42 floats + ring
    obs = np.zeros((1, 17), np.float32)
    for t in range(3000):
        nxt = np.full((1, 17), t + 1, np.float32)
        for b in (plain, compact):
            b.add(obs, np.zeros((1, 6)), np.zeros(1), nxt, np.ones(1))
        obs = nxt if (t + 1) % 1000 else np.zeros((1, 17), np.float32)
    size = lambda b: sum(v.numel() * v.element_size() for v in b.state_dict()["storage"].values())
    assert size(compact) < 0.6 * size(plain)


@pytest.mark.parametrize("members", [1, 2])
def test_a_checkpoint_file_holds_the_filled_slots_not_the_whole_capacity(tmp_path, members):
    """A 2M-step run's buffer has 1M slots from step 0; torch.save of a view writes the view's
    whole storage, so 10 Ant-v5 transitions were a 468 MB file (here 100K slots: 46 MB per
    member). Through the real store: the file grows with the filled slots (each holds obs + act +
    rew + not_done floats, a next-row index and a flag) and restores the same buffer."""
    obs_dim, act_dim, capacity = 105, 8, 100_000
    sizes = {}
    for fill in (10, 1000):
        buffer = ReplayBuffer(members, obs_dim, act_dim, capacity, "cpu")
        rng = np.random.default_rng(fill)
        obs = rng.random((members, obs_dim))
        for _ in range(fill):  # one episode: each next observation is the next slot's obs
            nxt = rng.random((members, obs_dim))
            buffer.add(obs, rng.random((members, act_dim)), rng.random(members), nxt,
                       np.ones(members))
            obs = nxt
        store = ckpt.CheckpointStore(tmp_path / f"fill{fill}")
        store.save({"replay": buffer.state_dict()}, fill, {})
        meta = store.latest_meta()
        sizes[fill] = meta["bytes"]
        twin = ReplayBuffer(members, obs_dim, act_dim, capacity, "cpu")
        twin.load_state_dict(store.load(meta)["replay"])
        assert all(torch.equal(buffer.storage[k], twin.storage[k]) for k in buffer.storage)
        assert torch.equal(buffer.next_index, twin.next_index)
    per_slot = (obs_dim + act_dim + 2) * 4 + 4 + 1  # floats, next-row index, is-final flag
    assert sizes[10] < 100_000 * members  # was 46 MB per member
    assert 0.95 <= (sizes[1000] - sizes[10]) / (990 * members * per_slot) < 1.1


# ---- files from others are data: the checkpoint format ---------------------------------------------
REPO = Path(__file__).resolve().parents[1]
TOY_ARGS = ["--algo", "td3", "--task", "ToyEnv", "--seed", "0", "--steps", "400", "--set",
            *[f"{k}={v}" for k, v in {"hidden": 16, "batch_size": 8, **LOOP_SETS}.items()]]


def rewrite_checkpoint(path, obj, fmt):
    """Replace a checkpoint's .pt by torch.save(obj) and recompute its record as the store
    writes it (bytes, sha256), with record format fmt: what anyone who can write there can do."""
    torch.save(obj, path)
    meta_path = path.with_suffix(ckpt.META_SUFFIX)
    record = json.loads(meta_path.read_text())
    record.update(format=fmt, bytes=path.stat().st_size, sha256=ckpt.file_digest(path))
    meta_path.write_text(json.dumps(record))


class RunsCode:
    def __init__(self, marker):
        self.marker = marker

    def __reduce__(self):
        import os
        return os.system, (f"touch {self.marker}",)


@pytest.mark.parametrize("fmt", [ckpt.FORMAT, 1])
def test_a_crafted_pickle_in_a_checkpoint_never_runs(tmp_path, fmt):
    _, path = interrupted_run(tmp_path)
    marker = tmp_path / "marker"
    rewrite_checkpoint(path, {"format": ckpt.FORMAT, "agent": RunsCode(marker)}, fmt)
    line = resume_refused(tmp_path)
    assert "not loaded" in line and "--fresh" in line
    assert ("--trust-old-checkpoint" in line) == (fmt == 1)
    assert not marker.exists()
    torch.load(path, weights_only=False)  # the payload is live: unpickled, it runs
    assert marker.exists()


def test_a_checkpoint_is_data_that_weights_only_loads(tmp_path):
    _, path = interrupted_run(tmp_path)
    record = json.loads(path.with_suffix(ckpt.META_SUFFIX).read_text())
    assert record["format"] == ckpt.FORMAT == 2
    raw = torch.load(path, weights_only=True)
    assert raw["format"] == ckpt.FORMAT and raw["replay"]["size"] == 300
    assert raw["envs"][0]["rng"]["np_random"][ckpt.TAG] == "Generator"


def as_pickled_format(payload):
    """A format-2 payload as format 1 wrote it: the same objects, numpy where the buffer kept
    numpy, MuJoCo's MjData / MjModel as nested pickles (test_old_mujoco_state_is_upgraded)."""
    import pickle
    replay = payload["replay"]
    for key in ("final_count", "is_final", "pending"):
        if replay.get(key) is not None:
            replay[key] = replay[key].numpy()
    for state, env in zip(payload["envs"], payload.pop("live_envs", [])):
        base = env.unwrapped
        if state["kind"] == "mujoco":
            state["physics"] = pickle.dumps(base.data)
        elif state["kind"] == "dmc":
            state["physics"].update(data=pickle.dumps(base._env.physics.data.ptr),
                                    model=pickle.dumps(base._env.physics.model.ptr))
    payload["format"] = 1
    return payload


def test_an_old_pickled_checkpoint_is_refused_unless_trusted_then_upgraded(tmp_path, capsys,
                                                                           monkeypatch):
    monkeypatch.setattr(ckpt, "TRUST_PICKLED", False)  # main() sets it; restored afterwards
    ref = tmp_path / "ref"
    main(TOY_ARGS + ["--out", str(ref)])
    out = tmp_path / "run"
    _, path = interrupted_run(out)
    store = ckpt.CheckpointStore(path.parent)
    rewrite_checkpoint(path, as_pickled_format(store.load(store.latest_meta())), 1)
    capsys.readouterr()
    args = TOY_ARGS + ["--out", str(out), "--set", "keep_checkpoint=true"]
    with pytest.raises(SystemExit) as code:
        main(args)
    err = capsys.readouterr().err.strip().splitlines()
    assert code.value.code == cli.EXIT_CHECKPOINT and len(err) == 1
    assert all(word in err[0] for word in ("pickled format", "--fresh", "--trust-old-checkpoint"))
    main(args + ["--trust-old-checkpoint"])  # loaded once ...
    assert_same_results(ref, out, [0])
    record = json.loads((out / "seed0" / "run.json").read_text())
    assert record["status"] == "finished" and [r["step"] for r in record["resumes"]] == [300]
    assert record["resumes"][0]["exact"]
    final = ckpt.group_folder(out, [0]) / "ckpt-000000000400.pt"  # ... and written as data
    assert json.loads(final.with_suffix(".json").read_text())["format"] == ckpt.FORMAT
    assert torch.load(final, weights_only=True)["step"] == 400


@pytest.mark.parametrize("task", ["Hopper-v5", "cheetah-run"])
def test_old_mujoco_state_is_upgraded_and_restores_exactly(task):
    env = envs.make(task, 0)
    env.reset(seed=0)
    actions = [env.action_space.sample() for _ in range(80)]
    for a in actions[:30]:
        obs = env.step(a)[0]
    payload = {"envs": [ckpt.env_state(env)], "live_envs": [env], "replay": {
        k: torch.zeros(1) for k in ("final_count", "is_final", "pending")}}
    old = as_pickled_format(payload)
    assert isinstance(old["envs"][0]["physics"], bytes) or \
        isinstance(old["envs"][0]["physics"]["data"], bytes)
    state = ckpt.upgrade_pickled(old)["envs"][0]
    expected = [env.step(a)[:4] for a in actions[30:]]
    fresh = envs.make(task, 0)
    assert ckpt.restore_env(fresh, state, obs, False, None)[1] == "restored"
    got = [fresh.step(a)[:4] for a in actions[30:]]
    assert all(np.array_equal(e[0], g[0]) and e[1:] == g[1:] for e, g in zip(expected, got))


@pytest.mark.parametrize("task", ["Hopper-v5", "cheetah-run"])
def test_env_state_through_the_store_restores_mid_episode_exactly(tmp_path, task):
    env, actions, obs = mid_episode(task, 30, 80)
    store = ckpt.CheckpointStore(tmp_path)
    store.save({"format": ckpt.FORMAT, "envs": [ckpt.env_state(env)]}, 30, {})
    state = store.load(store.latest_meta())["envs"][0]
    expected = [env.step(a)[:4] for a in actions[30:]]
    fresh = envs.make(task, 0, reward_noise=0.1)
    assert ckpt.restore_env(fresh, state, obs, False, None)[1] == "restored"
    got = [fresh.step(a)[:4] for a in actions[30:]]
    assert all(np.array_equal(e[0], g[0]) and e[1:] == g[1:] for e, g in zip(expected, got))
    assert np.array_equal(env.action_space.sample(), fresh.action_space.sample())


def test_to_data_round_trips_every_kind_of_value_through_weights_only(tmp_path):
    from collections import OrderedDict
    random.seed(3)
    np.random.seed(4)
    module_state = torch.nn.Linear(2, 1).state_dict()
    value = {"py_random": random.getstate(), "np_global": np.random.get_state(),
             "pcg": np.random.default_rng(5), "mt": np.random.Generator(np.random.MT19937(6)),
             "legacy": np.random.RandomState(7), "u32": np.arange(5, dtype=np.uint32),
             "scalar": np.float32(1.5), "flags": np.array([[True, False]]), "empty": b"",
             "big": 2**100, "nan": float("nan"), "tuple": (1, (2.0, None)), 3: "int key",
             "module": module_state, "node": ckpt.Node("tensor", torch.ones(2), "cpu")}
    torch.save(ckpt.to_data(value), tmp_path / "v.pt")
    back = ckpt.from_data(torch.load(tmp_path / "v.pt", weights_only=True))
    random.setstate(back["py_random"])
    assert random.random() == (random.seed(3), random.random())[1]
    np.random.set_state(back["np_global"])
    assert np.random.rand() == (np.random.seed(4), np.random.rand())[1]
    for key, fresh in (("pcg", np.random.default_rng(5)),
                       ("mt", np.random.Generator(np.random.MT19937(6)))):
        assert type(back[key]) is np.random.Generator and back[key].random() == fresh.random()
    assert back["legacy"].randn() == np.random.RandomState(7).randn()
    assert back["u32"].dtype == np.uint32 and back["u32"].tolist() == [0, 1, 2, 3, 4]
    assert type(back["scalar"]) is np.float32 and back["scalar"] == 1.5
    assert back["flags"].tolist() == [[True, False]] and back["empty"] == b""
    assert back["big"] == 2**100 and np.isnan(back["nan"]) and back["tuple"] == (1, (2.0, None))
    assert back[3] == "int key" and type(back["module"]) is OrderedDict
    assert back["module"]._metadata == module_state._metadata
    assert back["node"].kind == "tensor" and torch.equal(back["node"].value, torch.ones(2))


@pytest.mark.parametrize("value, where", [({"a": [1, {2}]}, r"checkpoint\['a'\]\[1\]: a set"),
                                          ({"f": lambda: 0}, "a function"),
                                          ({ckpt.TAG: 1}, "key '__ckpt__'"),
                                          ({(1, 2): 0}, r"key \(1, 2\)"),
                                          ([np.array(["x"])], "dtype <U1")])
def test_to_data_refuses_what_is_not_data_naming_where(value, where):
    with pytest.raises(CheckpointError, match=where) as info:
        ckpt.to_data(value)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize("tag", [{ckpt.TAG: "ndarray", "dtype": "|O8", "shape": [1],
                                  "scalar": False, "data": torch.zeros(8, dtype=torch.uint8)},
                                 {ckpt.TAG: "Generator", "state": {"bit_generator": "os"}},
                                 {ckpt.TAG: "import", "name": "os.system"}])
def test_a_crafted_tag_is_refused_in_one_line(tmp_path, tag):
    path = tmp_path / "ckpt-000000000001.pt"
    path.with_suffix(".json").write_text(json.dumps({"step": 1, "bytes": 0, "sha256": ""}))
    rewrite_checkpoint(path, {"format": ckpt.FORMAT, "agent": tag}, ckpt.FORMAT)
    store = ckpt.CheckpointStore(tmp_path)
    with pytest.raises(CheckpointError, match="cannot be read") as info:
        store.load(store.latest_meta())
    assert "\n" not in str(info.value) and "not loaded" in str(info.value)


PLUGIN_WITH_AN_OBJECT = '''
from examples.td3_layernorm import TD3LayerNorm


class Schedule:
    step = 0


class KeepsAnObject(TD3LayerNorm):
    def state_dict(self):
        return {**super().state_dict(), "schedule": Schedule()}
'''


def test_a_plugin_whose_state_dict_is_not_data_is_refused_before_training(tmp_path,
                                                                          monkeypatch, capsys):
    (tmp_path / "keeps_object.py").write_text(PLUGIN_WITH_AN_OBJECT)
    monkeypatch.syspath_prepend(str(tmp_path))
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as code:
        main(["--algo", "keeps_object:KeepsAnObject", *TOY_ARGS[2:], "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code.value.code == cli.EXIT_CHECKPOINT and len(err) == 1
    assert "plug-in keeps_object:KeepsAnObject" in err[0] and "docs/own_algorithm.md" in err[0]
    assert "state_dict()['schedule']: a Schedule is not data" in err[0]
    assert not (out / "seed0").exists()


@pytest.mark.parametrize("algo", list(registry.ALGORITHMS))
def test_every_algorithms_state_is_data_and_restores_through_weights_only(algo, tmp_path):
    if not available(algo):
        pytest.skip(f"{algo} is not implemented yet")
    agent, _ = updated_agent(algo, transitions=16, updates=2)
    torch.save(ckpt.to_data(ckpt.capture(agent, (ReplayBuffer,))), tmp_path / "agent.pt")
    twin = make_agent(algo, [0, 1], **SMALL.get(algo, {}))
    ckpt.restore(twin, ckpt.from_data(torch.load(tmp_path / "agent.pt", weights_only=True)))
    saved, restored = (ckpt.tensors_in(ckpt.capture(a, (ReplayBuffer,))) for a in (agent, twin))
    assert [n for n, _ in saved] == [n for n, _ in restored]
    assert all(torch.equal(x, y) for (_, x), (_, y) in zip(saved, restored))


def resume_refused(out, capsys=None):
    """Rerun the toy command on `out`: it must exit 4 (unusable checkpoint) with one line of
    stderr, which is returned. In a process of its own (the crafted pickles: nothing may run
    there; a fork of the warm process, tests/warm_fork.py), or, capsys given, through cli.main in
    this one."""
    if capsys is None:
        done = warm_fork.run([sys.executable, "-m", "algorithms.train", *TOY_ARGS, "--out",
                              str(out)], cwd=REPO, timeout=120)
        code, stderr = done.returncode, done.stderr
    else:
        capsys.readouterr()
        with pytest.raises(SystemExit) as stop:
            main(TOY_ARGS + ["--out", str(out)])
        code, stderr = stop.value.code, capsys.readouterr().err
    err = stderr.strip().splitlines()
    assert code == cli.EXIT_CHECKPOINT and len(err) == 1, stderr
    return err[0]


@pytest.mark.parametrize("payload", [{}, {"agent": 1, "replay": [], "step": "x"}])
def test_a_data_only_checkpoint_of_another_structure_is_one_line(tmp_path, payload, capsys):
    """Right hash, data only, its own configuration, but not what this code writes: one line,
    exit 4, run.json kept."""
    _, path = interrupted_run(tmp_path)
    before = (tmp_path / "seed0" / "run.json").read_text()
    config = torch.load(path, weights_only=True)["config"]
    rewrite_checkpoint(path, {"format": ckpt.FORMAT, "config": config, **payload}, ckpt.FORMAT)
    line = resume_refused(tmp_path, capsys)
    assert "does not hold what this code writes" in line and "--fresh" in line
    assert (tmp_path / "seed0" / "run.json").read_text() == before


def test_a_checkpoint_whose_embedded_config_differs_from_its_record_is_one_line(tmp_path,
                                                                                capsys):
    """The .pt holds another configuration than its .json record says (hash recomputed): one
    line, exit 4, run.json not left as it would be after a crash."""
    _, path = interrupted_run(tmp_path)
    payload = torch.load(path, weights_only=True)
    payload["config"]["hyperparams"]["tau"] = 0.5
    rewrite_checkpoint(path, payload, ckpt.FORMAT)
    before = (tmp_path / "seed0" / "run.json").read_text()
    line = resume_refused(tmp_path, capsys)
    assert "does not match its own record" in line and "'tau'" in line
    assert (tmp_path / "seed0" / "run.json").read_text() == before
