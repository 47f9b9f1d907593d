"""Tracking (algorithms/tracking.py): TensorBoard event files and an offline W&B run that hold
the same scalars as eval.csv and diagnostics.csv, read back with the readers those tools use;
no step twice after a resume; a missing package or an unknown tracker is one line."""
import csv
import importlib.util
import os
import signal
import struct
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from algorithms import tracking
from algorithms.run_guard import RunLock, seed_lock_name
from algorithms.train import TrainingInterrupted, train
from tests import warm_fork
from tests.helpers import small_hp
from tests.test_workflow import snakemake_env

ROOT = Path(__file__).resolve().parent.parent
HP = dict(steps=600, start_steps=200, eval_every=200, eval_episodes=1, diag_every=100,
          checkpoint_every=200, checkpoint_minutes=0)
HAS_TB = importlib.util.find_spec("tensorboardX") is not None and \
    importlib.util.find_spec("tensorboard") is not None
HAS_WANDB = importlib.util.find_spec("wandb") is not None
needs_tb = pytest.mark.skipif(not HAS_TB, reason="tensorboardX / tensorboard not installed: "
                                                 "make tracking (environment-tracking.lock)")


def csv_scalars(folder):
    """{tag: [(step, value as float32)]} from a seed folder's eval.csv and diagnostics.csv."""
    out = {}
    with open(folder / "eval.csv") as f:
        for row in csv.DictReader(f):
            for key in ("return_mean", "return_std"):
                out.setdefault(f"eval/{key}", []).append((int(row["step"]),
                                                          np.float32(row[key])))
    with open(folder / "diagnostics.csv") as f:
        for row in csv.DictReader(f):
            for key, value in row.items():
                if key != "step" and value != "":
                    out.setdefault(f"diagnostics/{key}", []).append((int(row["step"]),
                                                                     np.float32(value)))
    return out


def tensorboard_scalars(folder):
    """{tag: [(step, value)]} as TensorBoard itself reads seed{S}/tb/."""
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator
    acc = EventAccumulator(str(folder / "tb"), size_guidance={"scalars": 0})
    acc.Reload()
    return {tag: [(e.step, np.float32(e.value)) for e in acc.Scalars(tag)]
            for tag in acc.Tags()["scalars"]}


def wandb_history(folder):
    """The history rows of the one offline run in seed{S}/wandb/, read from its .wandb file
    (W&B's record log: a 7-byte header, then 32 KiB blocks of records, each a 7-byte header
    (crc, length, type: 1 full, 2 first, 3 middle, 4 last) and a protobuf Record)."""
    from wandb.proto import wandb_internal_pb2
    runs = sorted((folder / "wandb").glob("offline-run-*"))
    assert len(runs) == 1, runs
    data = next(runs[0].glob("run-*.wandb")).read_bytes()
    assert data[:4] == b":W&B"
    pos, part, rows, block = 7, b"", [], 32768
    while pos + 7 <= len(data):
        if block - pos % block < 7:  # a block's tail too short for a header is padding
            pos += block - pos % block
            continue
        _, length, kind = struct.unpack("<IHB", data[pos:pos + 7])
        if kind == 0:
            break
        part += data[pos + 7:pos + 7 + length]
        pos += 7 + length
        if kind in (1, 4):
            record = wandb_internal_pb2.Record()
            record.ParseFromString(part)
            part = b""
            if record.WhichOneof("record_type") == "history":
                rows.append({item.key or "/".join(item.nested_key): float(item.value_json)
                             for item in record.history.item})
    return rows


def assert_tensorboard_equals_csvs(folder):
    seen, wanted = tensorboard_scalars(folder), csv_scalars(folder)
    assert set(seen) == set(wanted)
    for tag, points in wanted.items():
        assert seen[tag] == points, tag  # every row once, in order, the CSV's value


def run(out, track, **kw):
    hp = small_hp("td3", **HP)
    return train("td3", "ToyEnv", [0, 1], hp, out, "cpu", progress=False, track=track, **kw)


@needs_tb
def test_tensorboard_event_files_hold_the_csv_rows(tmp_path):
    """The command line, as the workflow's train rule calls it."""
    sets = [f"{k}={v}" for k, v in {**HP, "hidden": 16, "batch_size": 8}.items() if k != "steps"]
    warm_fork.run([sys.executable, "-m", "algorithms.train", "--algo", "td3", "--task",
                   "ToyEnv", "--seed", "0", "1", "--steps", str(HP["steps"]), "--set", *sets,
                   "--out", str(tmp_path), "--device", "cpu", "--track", "tensorboard"],
                  cwd=ROOT, check=True)
    for s in (0, 1):
        folder = tmp_path / f"seed{s}"
        assert_tensorboard_equals_csvs(folder)
        scalars = tensorboard_scalars(folder)
        assert [step for step, _ in scalars["eval/return_mean"]] == [0, 200, 400, 600]
        assert len(scalars) > 2  # the diagnostics are there too
    assert tensorboard_scalars(tmp_path / "seed0") != tensorboard_scalars(tmp_path / "seed1")


@needs_tb
def test_resumed_runs_write_no_step_twice(tmp_path):
    """SIGTERM at 300 (checkpoint there), then a crash at 500 after the checkpoint at 400, whose
    row at 500 had reached the event file; the third call finishes. Every step once, equal to
    the CSVs, equal to an uninterrupted run's files."""
    with pytest.raises(TrainingInterrupted):
        run(tmp_path / "a", ["tensorboard"],
            callback=lambda step: step == 300 and signal.raise_signal(signal.SIGTERM))
    early, wanted = tensorboard_scalars(tmp_path / "a" / "seed0"), csv_scalars(tmp_path / "a" / "seed0")
    assert early["eval/return_mean"] == wanted["eval/return_mean"]  # steps 0, 200
    # a diagnostics row reaches its view at once, diagnostics.csv at the next evaluation
    assert [s for s, _ in early["diagnostics/q_mean"]] == [300]

    def crash(step):
        if step == 500:
            raise RuntimeError("crash for the test")
    with pytest.raises(RuntimeError):
        run(tmp_path / "a", ["tensorboard"], callback=crash)
    steps = [s for s, _ in tensorboard_scalars(tmp_path / "a" / "seed0")["diagnostics/q_mean"]]
    assert steps[-1] == 500  # written before the crash, after the last checkpoint (400)
    run(tmp_path / "a", ["tensorboard"])
    run(tmp_path / "b", ["tensorboard"])
    for s in (0, 1):
        assert_tensorboard_equals_csvs(tmp_path / "a" / f"seed{s}")
        assert tensorboard_scalars(tmp_path / "a" / f"seed{s}") == \
            tensorboard_scalars(tmp_path / "b" / f"seed{s}")
        assert len(list((tmp_path / "a" / f"seed{s}" / "tb").iterdir())) == 1


@needs_tb
def test_tracking_is_no_part_of_a_runs_identity(tmp_path, capsys):
    """A run made without tracking resumes with it (its earlier rows written first), and a
    finished run asked again with another tracking is not retrained."""
    with pytest.raises(TrainingInterrupted):
        run(tmp_path, [], callback=lambda step: step == 300 and signal.raise_signal(signal.SIGTERM))
    assert not (tmp_path / "seed0" / "tb").exists()
    run(tmp_path, ["tensorboard"])
    assert_tensorboard_equals_csvs(tmp_path / "seed0")
    before = (tmp_path / "seed0" / "eval.csv").read_text()
    capsys.readouterr()
    run(tmp_path, [])
    assert "already finished" in capsys.readouterr().err
    assert (tmp_path / "seed0" / "eval.csv").read_text() == before


@needs_tb
def test_views_written_afterwards_from_the_csvs(tmp_path, capsys):
    """`python -m algorithms.tracking write DIR`: a run made without tracking gets the views a
    tracked run wrote live (tracking changes no result); a seed being trained is left alone."""
    plain, tracked = tmp_path / "plain", tmp_path / "tracked"
    run(plain, [])
    run(tracked, ["tensorboard"])
    for s in (0, 1):
        assert csv_scalars(plain / f"seed{s}") == csv_scalars(tracked / f"seed{s}")
    with RunLock(plain, seed_lock_name(1)):
        assert tracking.write_views([tmp_path / "plain"], ["tensorboard"]) == 1
    assert "seed1: being trained" in capsys.readouterr().err
    assert not (plain / "seed1" / "tb").exists()
    assert tensorboard_scalars(plain / "seed0") == tensorboard_scalars(tracked / "seed0")
    assert tracking.main(["write", str(plain)]) == 0  # again: rewritten, not appended
    for s in (0, 1):
        assert tensorboard_scalars(plain / f"seed{s}") == tensorboard_scalars(tracked / f"seed{s}")


@pytest.mark.skipif(not HAS_WANDB, reason="wandb not installed: make tracking "
                                          "(environment-tracking.lock)")
def test_wandb_offline_run_history_holds_the_csv_rows(tmp_path, monkeypatch):
    for key in ("WANDB_MODE", "WANDB_API_KEY", "WANDB_PROJECT", "WANDB_DIR"):
        monkeypatch.delenv(key, raising=False)
    for key in ("WANDB_CONFIG_DIR", "WANDB_CACHE_DIR", "WANDB_DATA_DIR"):  # nothing in ~
        monkeypatch.setenv(key, str(tmp_path / key.lower()))
    run(tmp_path, ["wandb"])
    import wandb
    # run.finish() returns before W&B's service process has written the run's file (seen: a
    # seed's file still 7 bytes, or cut in a record); teardown waits for that process to end
    wandb.teardown()
    for s in (0, 1):
        folder = tmp_path / f"seed{s}"
        history, wanted = wandb_history(folder), csv_scalars(folder)
        for tag, points in wanted.items():
            got = [(int(row["_step"]), np.float32(row[tag])) for row in history if tag in row]
            assert got == points, tag
        logged = {k for row in history for k in row if not k.startswith("_")}
        assert logged == set(wanted)


def test_trackers_are_imported_only_when_asked_for():
    code = ("import sys, algorithms.train, algorithms.cli, algorithms.tracking; "
            "print([m for m in ('wandb', 'tensorboardX', 'tensorboard') if m in sys.modules])")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "[]"


def test_a_missing_package_is_one_line_naming_it(monkeypatch):
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec",
                        lambda name, *a: None if name == "wandb" else real(name, *a))
    with pytest.raises(tracking.TrackingError) as error:
        tracking.check(["wandb"])
    message = str(error.value)
    assert "\n" not in message and "package wandb" in message
    assert "make tracking" in message and tracking.LOCK in message


def without_package(tmp_path, module):
    """The environment of a Python in which `module` cannot be found (importlib's own rule: a
    None in sys.modules), set at start-up by a sitecustomize on PYTHONPATH."""
    shim = tmp_path / "shim"
    shim.mkdir()
    (shim / "sitecustomize.py").write_text(f"import sys\nsys.modules[{module!r}] = None\n")
    return snakemake_env({**os.environ, "PYTHONPATH": str(shim)})


def test_a_missing_package_stops_the_cli_and_the_workflow_in_one_line(tmp_path):
    env = without_package(tmp_path, "tensorboardX")
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "algorithms.train", "--algo", "td3", "--task",
                             "ToyEnv", "--out", str(out), "--track", "tensorboard"], cwd=ROOT,
                            capture_output=True, text=True, env=env)
    assert result.returncode == 1 and not out.exists()
    assert result.stderr == ("error: tracking with tensorboard needs the package tensorboardX, "
                             "which is not installed: `make tracking` (pip install -r "
                             "environment-tracking.lock)\n")
    result = dry_run(tmp_path / "wf", "{track: [tensorboard]}", env)
    assert result.returncode != 0
    assert result.stderr.strip().splitlines()[-1] == (
        "config error: train.track: tracking with tensorboard needs the package tensorboardX, "
        "which is not installed: `make tracking` (pip install -r environment-tracking.lock)")


def test_an_unknown_tracker_stops_the_cli_before_any_work(tmp_path):
    out = tmp_path / "run"
    result = subprocess.run([sys.executable, "-m", "algorithms.train", "--algo", "td3", "--task",
                             "ToyEnv", "--out", str(out), "--track", "tensorbord"], cwd=ROOT,
                            capture_output=True, text=True)
    assert result.returncode == 1
    assert result.stderr == "error: unknown tracker 'tensorbord': valid are tensorboard, wandb\n"
    assert not out.exists()


def test_asks_reads_the_config_the_arguments_name(tmp_path):
    with_track, without = tmp_path / "a.yaml", tmp_path / "b.yaml"
    with_track.write_text("train:\n  track: [tensorboard]\n")
    without.write_text("train:\n  threads: 1\n")
    assert tracking.main(["asks", "--configfile", str(with_track)]) == 0
    assert tracking.main([]) == 2
    assert tracking.main(["asks", "--configfile", str(without)]) == 1
    assert tracking.main(["asks", f"--configfile={without}", "--cores", "2"]) == 1
    assert tracking.main(["asks", "--configfile", str(without), str(with_track)]) == 0


def dry_run(folder, train_section, env=None):
    """`snakemake all -n -p` of a one-run config with this `train:` section."""
    folder.mkdir()
    config = folder / "config.yaml"
    config.write_text(
        f"train: {train_section}\n"
        "variants: {td3: {algo: td3}}\n"
        "experiments:\n  e: {variants: [td3], tasks: [ToyEnv], seeds: [0],\n"
        "      budget: {steps: 100, eval_every: 50}, figures: [learning_curves]}\n")
    argv = [str(Path(sys.executable).parent / "snakemake"), "-s", str(ROOT / "Snakefile"),
            "--directory", str(folder / "wd"), "all", "-n", "-p", "--cores", "1",
            f"--configfile={config}"]
    if env is None:
        return warm_fork.run(argv, env=snakemake_env(), timeout=300)
    # an environment that acts at start-up (without_package's sitecustomize): a real process
    return subprocess.run(argv, capture_output=True, text=True, timeout=300, env=env)


def dry_run_commands(folder, train_section):
    result = dry_run(folder, train_section)
    assert result.returncode == 0, result.stderr[-2000:]
    return [line for line in result.stdout.splitlines() if "-m algorithms.train " in line]


def test_the_workflow_passes_train_track_to_every_train_job(tmp_path):
    commands = dry_run_commands(tmp_path / "a", "{track: [tensorboard, wandb]}")
    assert commands and all(" --track tensorboard wandb " in c for c in commands)
    commands = dry_run_commands(tmp_path / "b", "{threads: 1}")
    assert commands and not any("--track" in c for c in commands)
