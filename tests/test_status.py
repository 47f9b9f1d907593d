"""analysis/status.py (`make status`) on hand-made results folders and on real runs; and
`make tables` going on after Snakemake is killed with SIGKILL mid-grid (profiles/default:
rerun-incomplete; workflow/scripts/stale_lock.py)."""
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from analysis import status
from tests import warm_fork
from tests.test_workflow import ENV, ROOT, job_counts

BUDGET = "steps1000-eval200-start100"


def make_run(results, variant, seed, record=None, evals=(), task="Hopper-v5", budget=BUDGET,
             group=None, raw=None):
    """A seed folder as a training process leaves it: run.json (or raw text) and eval.csv."""
    folder = Path(results, "runs", task, variant, budget, *([group] if group else []),
                  f"seed{seed}")
    folder.mkdir(parents=True)
    if raw is not None:
        (folder / "run.json").write_text(raw)
    elif record is not None:
        full = {"status": "running", "steps_done": 0, "wall_s": 0.0,
                "hyperparams": {"steps": 1000, "eval_every": 200, "start_steps": 100}}
        full.update(record)
        (folder / "run.json").write_text(json.dumps(full))
    lines = ["step,return_mean,return_std,returns,wall_s"]
    lines += [f"{s},{r},0,{r},{w}" for s, r, w in evals]
    (folder / "eval.csv").write_text("\n".join(lines) + "\n")
    return folder


def cli(*args, cwd=ROOT):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    result = subprocess.run([sys.executable, "-m", "analysis.status", *map(str, args)],
                            cwd=cwd, capture_output=True, text=True, timeout=120, env=env)
    assert result.returncode == 0, result.stderr
    assert result.stderr == ""  # no traceback, no warning
    return result.stdout


def row(text, *key):
    """The counts of the summary row that starts with key: {state: n}."""
    lines = text.splitlines()
    header = next(line.split() for line in lines if line.split()[:1] in (["variant"],
                                                                         ["experiment"]))
    for line in lines:
        cells = line.split()
        if cells[:len(key)] == list(key) and len(cells) == len(header):
            return dict(zip(header[len(key):], map(int, cells[len(key):])))
    raise AssertionError(f"no row {key} in\n{text}")


def test_eta_from_the_speed_between_the_last_two_evaluations_past_start_steps(tmp_path):
    # evaluations at 0 (wall 0.5) and 100 (wall 1.0) lie in the random start phase (fast);
    # past it: 200 steps in 10 s = 20 steps/s; 600 steps left = 30 s, less 10 s since written
    folder = make_run(tmp_path, "td3", 0, {"steps_done": 400, "wall_s": 21.0},
                      evals=[(0, 1.0, 0.5), (100, 2.0, 1.0), (200, 5.0, 11.0), (400, 9.5, 21.0)])
    run = status.read_run(folder)
    assert status.speed(run) == 20.0
    run["age"] = 10.0
    assert status.eta_seconds(run) == 20.0
    assert "eval 9.5 at step 400" in status.describe(run)
    run["age"] = 3 * 200 / 20 + 61  # longer than three evaluations take: killed or stalled
    assert status.eta_seconds(run) is None
    assert "killed or stalled?" in status.describe(run)
    # one evaluation from start_steps on only: no speed, no ETA (not the start phase's speed)
    early = status.read_run(make_run(tmp_path, "td3", 1, {"steps_done": 100, "wall_s": 1.0},
                                     evals=[(0, 1.0, 0.5), (100, 2.0, 1.0)]))
    assert status.speed(early) is None and status.eta_seconds(early) is None
    # a process heading for a stage (run.json "until" while running): the ETA is to the stage,
    # 200 steps at 20 steps/s less 5 s since written
    staged = status.read_run(make_run(tmp_path, "td3", 2, {"steps_done": 400, "until": 600},
                                      evals=[(200, 5.0, 11.0), (400, 9.5, 21.0)]))
    staged["age"] = 5.0
    assert status.eta_seconds(staged) == 5.0
    assert "step 400/600 (stage; budget 1000)" in status.describe(staged)


def hand_made_grid(results):
    make_run(results, "td3", 0, {"status": "finished", "steps_done": 1000, "wall_s": 50.0},
             evals=[(0, 1, 0.1), (1000, 3, 50.0)])
    running = make_run(results, "td3", 1, {"steps_done": 400, "wall_s": 21.0},
                       evals=[(0, 1.0, 0.5), (200, 5.0, 11.0), (400, 9.5, 21.0)])
    # caught mid-write: the last line of eval.csv is partial
    with open(running / "eval.csv", "a") as f:
        f.write("600,12.")
    make_run(results, "td3", 2, {"status": "paused", "steps_done": 500, "until": 500,
                                 "wall_s": 25.0}, evals=[(0, 1, 0.1), (400, 3, 20.0)])
    make_run(results, "ebp", 0, {"status": "failed", "steps_done": 200,
                                 "error": "RuntimeError: out of memory"})
    make_run(results, "ebp", 1, {"status": "diverged", "steps_done": 300, "divergence": {
        "message": "diverged at step 300: diagnostic 'critic_loss' is not finite"}})
    make_run(results, "ebp", 2, {"interrupted": {"signal": "SIGTERM", "step": 350},
                                 "steps_done": 200})
    make_run(results, "ebp", 3, raw='{"status": "runn')  # run.json caught mid-write
    return running


def test_a_grid_being_written_without_config(tmp_path):
    hand_made_grid(tmp_path)
    out = cli(tmp_path)
    assert row(out, "td3", BUDGET) == {"finished": 1, "running": 1, "paused": 1, "stopped": 0,
                                       "failed": 0, "diverged": 0, "unreadable": 0}
    assert row(out, "ebp", BUDGET) == {"finished": 0, "running": 0, "paused": 0, "stopped": 1,
                                       "failed": 1, "diverged": 1, "unreadable": 1}
    lines = out.splitlines()
    (running,) = [x for x in lines if x.startswith("running ")]
    assert "step 400/1000" in running and "eval 9.5 at step 400" in running  # partial row skipped
    assert "20.0 steps/s" in running and "ETA 0:00:" in running
    (paused,) = [x for x in lines if x.startswith("paused ")]
    assert paused.endswith("paused at stage 500 of 1000 steps (no ETA)")
    (unreadable,) = [x for x in lines if x.startswith("unreadable ")]
    assert "seed3" in unreadable and "not valid JSON" in unreadable
    assert any(x.startswith("failed ") and "out of memory" in x for x in lines)
    assert any(x.startswith("diverged ") and "critic_loss" in x for x in lines)
    assert any(x.startswith("stopped ") and "SIGTERM at step 350" in x for x in lines)
    assert "missing" not in lines[1]  # without a config nothing can be missing


def test_with_config_counts_missing_runs_of_the_plan(tmp_path):
    results = tmp_path / "res"
    hand_made_grid(results)
    cfg = {"results": str(results),
           "variants": {"td3": {"algo": "td3"},
                        "td3-again": {"algo": "td3"},  # the same settings: td3's runs
                        "td3-d1": {"algo": "td3", "set": {"policy_freq": 1}}},
           "experiments": {
               "a": {"variants": ["td3", "td3-again", "ebp"], "tasks": ["Hopper-v5"],
                     "seeds": [0, 1, 2, 3], "budget": {"steps": 1000, "eval_every": 200,
                                                       "start_steps": 100}},
               "b": {"variants": ["td3-d1"], "tasks": ["Hopper-v5", "Ant-v5"], "seeds": [0],
                     "budget": {"steps": 1000, "eval_every": 200, "start_steps": 100}}}}
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg))
    out = cli("--configfile", path)
    td3 = {"finished": 1, "running": 1, "paused": 1, "stopped": 0, "failed": 0, "diverged": 0,
           "unreadable": 0, "missing": 1}
    assert row(out, "a", "td3") == td3
    assert row(out, "a", "td3-again") == td3
    assert row(out, "a", "ebp") == {"finished": 0, "running": 0, "paused": 0, "stopped": 1,
                                    "failed": 1, "diverged": 1, "unreadable": 1, "missing": 0}
    assert row(out, "b", "td3-d1")["missing"] == 2
    # a run shared by two variants is listed once
    assert sum(x.startswith("running ") for x in out.splitlines()) == 1


def test_with_config_finds_seed_groups(tmp_path):
    results = tmp_path / "res"
    make_run(results, "td3", 0, {"status": "finished", "steps_done": 1000}, group="seeds0-1")
    make_run(results, "td3", 1, {"status": "finished", "steps_done": 1000}, group="seeds0-1")
    cfg = {"results": str(results), "train": {"seeds_per_job": 2},
           "experiments": {"a": {"variants": ["td3"], "tasks": ["Hopper-v5"], "seeds": [0, 1, 2, 3],
                                 "budget": {"steps": 1000, "eval_every": 200,
                                            "start_steps": 100}}}}
    path = tmp_path / "cfg.yaml"
    path.write_text(yaml.safe_dump(cfg))
    counts = row(cli("--configfile", path), "a", "td3")
    assert counts["finished"] == 2 and counts["missing"] == 2


def test_bad_input_is_one_line(tmp_path):
    for args, expected in (([tmp_path / "nowhere"], "is not a folder"),
                           ([], "give a results folder, or --configfile")):
        result = subprocess.run([sys.executable, "-m", "analysis.status", *map(str, args)],
                                cwd=ROOT, capture_output=True, text=True, timeout=60)
        assert result.returncode == 2
        assert len(result.stderr.strip().splitlines()) == 1 and expected in result.stderr
    bad = tmp_path / "bad.yaml"
    bad.write_text("experiments: {e: {variants: [td3], tasks: [Hopper-v5], seeds: 3}}\n")
    result = subprocess.run([sys.executable, "-m", "analysis.status", "--configfile", str(bad)],
                            cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert result.returncode != 0
    assert result.stderr.strip().splitlines() == [
        "config error: experiments.e: 'budget' is a required property"]


def test_a_real_tiny_run(tmp_path):
    results = tmp_path / "res"
    out = results / "runs/InvertedPendulum-v5/td3/steps200-eval100-start50"
    warm_fork.run([sys.executable, "-m", "algorithms.train", "--algo", "td3", "--task",
                   "InvertedPendulum-v5", "--seed", "0", "--steps", "200", "--set",
                   "start_steps=50", "eval_every=100", "hidden=16", "batch_size=16",
                   "eval_episodes=1", "--out", str(out)], cwd=ROOT, check=True, timeout=300)
    cfg = tmp_path / "cfg.yaml"
    cfg.write_text(yaml.safe_dump({"experiments": {"tiny": {
        "variants": ["td3"], "tasks": ["InvertedPendulum-v5"], "seeds": [0, 1],
        "budget": {"steps": 200, "eval_every": 100, "start_steps": 50}}}}))
    counts = row(cli(results, "--configfile", cfg), "tiny", "td3")
    assert counts["finished"] == 1 and counts["missing"] == 1
    run = status.read_run(out / "seed0")
    assert run["state"] == "finished"
    assert [r[0] for r in status.evaluations(out / "seed0")[0]] == [0, 100, 200]


# ------------------------------------------------------------ make tables after a SIGKILL
def _record(path):
    try:
        return json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None


def _make_tables(venv, workdir, cfg, log, **popen):
    """`make tables` exactly as a user runs it, on this test's venv and config (-o: the venv
    is there, never reinstalled); its output into the file log."""
    argv = ["make", "-s", "-o", str(venv / ".installed"), f"VENV={venv}", "tables",
            f"ARGS=--directory {workdir} --configfile {cfg}"]
    return subprocess.Popen(argv, cwd=ROOT, env=ENV, stdout=open(log, "w"),
                            stderr=subprocess.STDOUT, **popen)


@pytest.mark.slow
def test_make_tables_goes_on_after_snakemake_is_killed(tmp_path):
    venv = Path(sys.executable).parent.parent
    workdir, cfg = tmp_path / "wd", tmp_path / "cfg.yaml"
    budget = {"eval_every": 250, "start_steps": 100}
    cfg.write_text(yaml.safe_dump({
        "results": "res",
        "train": {"set": {"hidden": 16, "batch_size": 16, "eval_episodes": 1,
                          "diag_every": 100, "checkpoint_every": 250}},
        "experiments": {
            "short": {"variants": ["td3"], "tasks": ["InvertedPendulum-v5"], "seeds": [0],
                      "budget": {"steps": 250, **budget}, "tables": ["results"]},
            "long": {"variants": ["td3"], "tasks": ["InvertedPendulum-v5"], "seeds": [0],
                     "budget": {"steps": 3000, **budget}, "tables": ["results"]}}}))
    runs = workdir / "res/runs/InvertedPendulum-v5/td3"
    short, long = runs / "steps250-eval250-start100/seed0", runs / "steps3000-eval250-start100/seed0"
    first = _make_tables(venv, workdir, cfg, tmp_path / "first.log", start_new_session=True)
    deadline = time.time() + 400
    while time.time() < deadline and first.poll() is None:
        done, going = _record(short / "run.json"), _record(long / "run.json")
        if (done or {}).get("status") == "finished" and (going or {}).get("steps_done", 0) >= 750:
            break
        time.sleep(0.2)
    assert first.poll() is None, (tmp_path / "first.log").read_text()[-3000:]
    assert (going or {}).get("steps_done", 0) >= 750, "the grid did not get under way in time"
    # the grid under way, as `make status` shows it
    seen = cli("res", "--configfile", cfg, cwd=workdir)
    assert row(seen, "short", "td3")["finished"] == 1
    assert row(seen, "long", "td3")["running"] == 1
    (line,) = [x for x in seen.splitlines() if x.startswith("running ")]
    assert "steps/s" in line and "ETA 0:" in line
    os.killpg(first.pid, signal.SIGKILL)  # Snakemake, its shell and the training job at once
    first.wait()
    assert list((workdir / ".snakemake/locks").glob("*.lock")), "no stale lock to go past"
    finished = {p.name: p.stat().st_mtime_ns for p in short.iterdir()}

    second = _make_tables(venv, workdir, cfg, tmp_path / "second.log")
    second.wait(timeout=500)
    log = (tmp_path / "second.log").read_text()
    assert second.returncode == 0, log[-3000:]
    assert "removed Snakemake's lock" in log
    assert job_counts(log)["train"] == 1  # only the killed run; the finished one is kept
    assert {p.name: p.stat().st_mtime_ns for p in short.iterdir()} == finished
    record = _record(long / "run.json")
    assert record["status"] == "finished"
    assert record["resumes"] and record["resumes"][0]["step"] >= 250  # from its checkpoint
    assert (workdir / "res/tables/long_results.md").is_file()
    after = cli("res", "--configfile", cfg, cwd=workdir)
    assert after.splitlines()[-1] == "in all: 2 finished"


def test_a_live_snakemakes_lock_is_kept_and_a_dead_ones_removed(tmp_path):
    from workflow.scripts import stale_lock

    folder = tmp_path / "wd"
    (folder / ".snakemake/locks").mkdir(parents=True)
    lock = folder / ".snakemake/locks/0.input.lock"
    lock.write_text("res/x\n")
    fake = tmp_path / "bin" / "snakemake"  # a process named like Snakemake, working in folder
    fake.parent.mkdir()
    fake.write_text("import time\ntime.sleep(60)\n")
    job = tmp_path / ".snakemake/scripts/tmpjob.py"  # a job script: only its path says snakemake
    job.parent.mkdir(parents=True)
    job.write_text("import time\ntime.sleep(60)\n")
    other = subprocess.Popen([sys.executable, str(job)], cwd=folder)
    try:
        live = subprocess.Popen([sys.executable, str(fake)], cwd=folder)
        try:
            time.sleep(0.5)
            assert stale_lock.snakemake_in(folder) == [live.pid]
            assert stale_lock.main(["--directory", str(folder)]) == 0 and lock.exists()
        finally:
            live.kill()
            live.wait()
        assert stale_lock.snakemake_in(folder) == []
        assert stale_lock.main([f"--directory={folder}"]) == 0 and not lock.exists()
    finally:
        other.kill()
        other.wait()
