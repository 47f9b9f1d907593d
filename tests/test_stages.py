"""Runs that stop at a stage and go on later (`until`), the wall-clock checkpoint cadence, and the
last partial diagnostics interval (docs/checkpoint.md, "Stages")."""
import json
import subprocess
import sys

import pytest

from algorithms import registry
from algorithms.train import TrainingDiverged, TrainingInterrupted, train
from tests.helpers import small_hp
from tests.test_checkpoint import assert_same_results, ckpt_steps, interrupt_at

LOOP = {"start_steps": 200, "eval_every": 200, "eval_episodes": 1, "diag_every": 100}
SMALL = {"ebp": {"cvae_hidden": 16, "cvae_q_z": "encoder"}}


def hp_of(algo, steps, **overrides):
    return small_hp(algo, steps=steps, **LOOP, **SMALL.get(algo, {}), **overrides)


def record(out, seed):
    return json.loads((out / f"seed{seed}" / "run.json").read_text())


def test_a_run_heading_for_a_stage_says_so_while_it_runs(tmp_path):
    """run.json "until" while the process runs to a stage (make status's ETA is to it), and no
    "until" while a later process runs to the budget."""
    hp, seen = hp_of("td3", 800), {}

    def look(step):
        if step in (500, 700):
            seen[step] = record(tmp_path, 0)
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=False, until=600, callback=look)
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=False, callback=look)
    assert seen[500]["status"] == "running" and seen[500]["until"] == 600
    assert seen[700]["status"] == "running" and "until" not in seen[700]


def test_a_resumed_run_states_its_stage_before_its_next_evaluation(tmp_path):
    """Resumed from a checkpoint mid-interval and heading for a stage, run.json says "until" from
    the first step on, not only from the next evaluation (make status's ETA was to the budget
    for up to one evaluation interval after every resume)."""
    hp, seen = hp_of("td3", 1200), {}
    with pytest.raises(TrainingInterrupted):  # SIGTERM mid-interval, as the long runs stop
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False, until=600,
              callback=interrupt_at(250))

    def look(step):
        seen.setdefault(step, record(tmp_path, 0))
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=False, until=600, callback=look)
    first = min(seen)  # the first step after the resume, before the evaluation at 400
    assert first < 400 and record(tmp_path, 0)["status"] == "paused"
    assert seen[first]["status"] == "running" and seen[first]["until"] == 600
    assert seen[first]["resumes"][-1]["step"] == 250


@pytest.mark.parametrize("algo", ["td3", "ebp"])
def test_paused_and_continued_equals_straight(tmp_path, algo):
    """600 steps paused, then continued to the 1200-step budget, against 1200 straight: the
    same eval.csv and diagnostics.csv; the pause keeps its checkpoint and says "paused"."""
    hp = hp_of(algo, 1200)
    straight, staged = tmp_path / "straight", tmp_path / "staged"
    train(algo, "ToyEnv", [0, 1], hp, straight, progress=False)
    train(algo, "ToyEnv", [0, 1], hp, staged, progress=False, until=600)
    for s in (0, 1):
        paused = record(staged, s)
        assert paused["status"] == "paused" and paused["until"] == 600
        assert paused["steps_done"] == 600 and paused["hyperparams"]["steps"] == 1200
    assert ckpt_steps(staged) == [600]  # forced at the stage and kept
    # asked for the same stage again: nothing to do, nothing rewritten
    before = (staged / "seed0" / "eval.csv").read_bytes()
    train(algo, "ToyEnv", [0, 1], hp, staged, progress=False, until=600)
    assert (staged / "seed0" / "eval.csv").read_bytes() == before
    train(algo, "ToyEnv", [0, 1], hp, staged, progress=False)  # goes on to the budget
    assert_same_results(straight, staged, [0, 1])
    for s in (0, 1):
        done = record(staged, s)
        assert done["status"] == "finished" and "until" not in done
        assert done["resumes"][-1]["step"] == 600
    assert ckpt_steps(staged) == []  # deleted at finish like any run's


def test_a_stage_is_a_multiple_of_the_evaluation_and_diagnostics_cadence(tmp_path):
    hp = hp_of("td3", 1200)
    for until, word in [(300, "multiple of eval_every"), (5000, "in [1, steps = 1200]"),
                        (0, "in [1, steps"), (250, "multiple")]:
        with pytest.raises(registry.ConfigError, match=word.replace("[", r"\[")):
            train("td3", "ToyEnv", [0], hp, tmp_path, progress=False, until=until)
    assert not (tmp_path / "seed0").exists()  # refused before any work
    done = subprocess.run([sys.executable, "-m", "algorithms.train", "--algo", "td3", "--task",
                           "ToyEnv", "--steps", "1200", "--until", "300", "--out", str(tmp_path),
                           "--set", "eval_every=200"], capture_output=True, text=True)
    assert done.returncode != 0 and done.stderr.count("\n") == 1
    assert "bad stage --until 300" in done.stderr


def test_the_wall_clock_cadence_checkpoints_without_changing_results(tmp_path, monkeypatch):
    """checkpoint_minutes: a checkpoint once that much time passed (here: a clock that jumps an
    hour every 40th call), results identical to a run without one; not part of the identity."""
    from algorithms import run_identity
    import algorithms.train as train_module

    hp = hp_of("td3", 600, checkpoint_every=0)
    train("td3", "ToyEnv", [0], hp, tmp_path / "plain", progress=False)
    calls = iter(range(10**9))
    monkeypatch.setattr(train_module.time, "monotonic", lambda: 3600.0 * (next(calls) // 40))
    ticked = hp_of("td3", 600, checkpoint_every=0, checkpoint_minutes=1, keep_checkpoint=True)
    train("td3", "ToyEnv", [0], ticked, tmp_path / "ticked", progress=False)
    assert_same_results(tmp_path / "plain", tmp_path / "ticked", [0])
    count = record(tmp_path / "ticked", 0)["checkpoint"]["count"]
    assert 5 <= count <= 60, count  # by the clock (16 here), not one per step (600)
    assert run_identity.first_difference("td3", hp, ticked) is None


def test_the_start_line_says_when_the_first_checkpoint_comes_and_a_rerun_without_one(
        tmp_path, capsys, monkeypatch):
    import io

    import algorithms.progress as progress_module

    terminal = io.StringIO()
    terminal.isatty = lambda: True
    real = progress_module.Progress.__init__
    monkeypatch.setattr(progress_module.Progress, "__init__",
                        lambda self, label, total, stream=None: real(self, label, total, terminal))
    hp = hp_of("td3", 400, checkpoint_every=0, checkpoint_minutes=10)
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=True)
    assert "from step 0: runs to step 400; first checkpoint: 10 min from now" in \
        terminal.getvalue()
    staged = hp_of("td3", 1200, checkpoint_every=400)
    train("td3", "ToyEnv", [0], staged, tmp_path / "staged", progress=True, until=600)
    assert ("pauses at step 600 (budget 1200); first checkpoint: step 400 or 10 min from now, "
            "whichever comes first") in terminal.getvalue()
    assert "no checkpoint" not in capsys.readouterr().err  # logs: quiet
    # a run killed before its first checkpoint: run.json says running, no checkpoint
    rec = record(tmp_path, 0)
    rec["status"] = "running"
    (tmp_path / "seed0" / "run.json").write_text(json.dumps(rec))
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)
    assert "no checkpoint: starting from step 0" in capsys.readouterr().err


def test_a_nan_in_the_last_partial_interval_is_diverged_not_finished(tmp_path):
    """1500 steps with diag_every 1000 and a NaN at update 1200: the partial interval
    1001-1500 is written, checked, and the run is diverged."""
    hp = small_hp("td3", steps=1500, start_steps=200, eval_every=500, eval_episodes=1,
                  diag_every=1000, debug_nan_at_step=1200)
    with pytest.raises(TrainingDiverged, match="steps 1001-1500"):
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)
    assert record(tmp_path, 0)["status"] == "diverged"
    rows = (tmp_path / "seed0" / "diagnostics.csv").read_text().splitlines()
    assert rows[-1].startswith("1500,")


def test_a_run_shorter_than_diag_every_is_checked(tmp_path):
    hp = small_hp("td3", steps=300, start_steps=100, eval_every=300, eval_episodes=1,
                  diag_every=1000, debug_nan_at_step=200)
    with pytest.raises(TrainingDiverged, match="steps 1-300"):
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)
    assert record(tmp_path, 0)["status"] == "diverged"


def test_nonfinite_parameters_at_the_end_are_diverged(tmp_path, monkeypatch):
    """A weight that goes NaN after the last diagnostics flush, with no checkpoint to come: the
    final check at the end of the run catches it (an infinite learning rate is refused up
    front since the registry's range checks)."""
    import torch

    import algorithms.train as train_module

    agents = []
    original = train_module._Run.__init__

    def init(self, *args, **kwargs):
        original(self, *args, **kwargs)
        agents.append(self.agent)

    def poison(step):
        if step == 300:
            with torch.no_grad():
                agents[0].actor.net.layers[0].weight[0, 0, 0] = float("nan")

    monkeypatch.setattr(train_module._Run, "__init__", init)
    hp = small_hp("td3", steps=300, start_steps=100, eval_every=300, eval_episodes=1,
                  diag_every=100, checkpoint_every=0)
    with pytest.raises(TrainingDiverged) as info:
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False, callback=poison)
    assert info.value.info["detected_by"] == "final check"
    assert record(tmp_path, 0)["status"] == "diverged"


@pytest.mark.slow
def test_the_workflow_pauses_at_until_and_a_longer_config_continues_the_same_folder(tmp_path):
    """An experiment with `until: 120` pauses the 240-step run; the same config without `until`
    continues that folder (no retrain from 0) to the budget, and the result is the straight run's;
    a third plan trains nothing."""
    import yaml

    from tests.test_workflow import job_counts, snakemake

    def config(name, until=None):
        exp = {"variants": ["td3"], "tasks": ["ToyEnv"], "seeds": [0],
               "budget": {"steps": 240, "eval_every": 60, "start_steps": 50}}
        if until:
            exp["until"] = until
        cfg = {"variants": {"td3": {"algo": "td3"}},
               "train": {"set": {"hidden": 16, "batch_size": 8, "eval_episodes": 1,
                                 "diag_every": 60}},
               "experiments": {"e": exp}}
        path = tmp_path / f"{name}.yaml"
        path.write_text(yaml.safe_dump(cfg))
        return f"--configfile={path}"

    workdir = tmp_path / "wd"
    run = workdir / "results" / "runs" / "ToyEnv" / "td3" / "steps240-eval60-start50"
    tidy = "results/tidy/e.csv"  # the runs' first reader: the train jobs and no table script
    first = snakemake(tidy, "--cores", "1", config("staged", 120), workdir=workdir)
    assert first.returncode == 0, first.stderr[-2000:]
    assert record(run, 0)["status"] == "paused" and record(run, 0)["steps_done"] == 120
    again = snakemake(tidy, "-n", "--quiet", "rules", config("staged", 120), workdir=workdir)
    assert "train" not in job_counts(again.stdout), again.stdout
    # a stage off the cadence is refused by the plan: tests/test_plan.py (bad configs)
    full = snakemake(tidy, "--cores", "1", config("full"), workdir=workdir)
    assert full.returncode == 0, full.stderr[-2000:]
    done = record(run, 0)
    assert done["status"] == "finished" and done["resumes"][0]["step"] == 120
    straight = tmp_path / "straight"
    hp = small_hp("td3", steps=240, start_steps=50, eval_every=60, eval_episodes=1,
                  diag_every=60, hidden=16, batch_size=8)
    train("td3", "ToyEnv", [0], hp, straight, progress=False)
    assert_same_results(straight, run, [0])
    last = snakemake(tidy, "-n", "--quiet", "rules", config("full"), workdir=workdir)
    assert "train" not in job_counts(last.stdout), last.stdout
