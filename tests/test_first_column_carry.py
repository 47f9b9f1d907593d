"""Carrying the first-column study's unfinished runs to a new machine
(studies/first_column/carry.py): a run stopped by SIGTERM, packed with its checkpoint, unpacked
into an empty results folder and resumed there equals the run made straight, also where the
committed run files have gone past the checkpoint; a corrupt carried file is refused in one line;
a run that reached its stage drops its carried checkpoint."""
import json

import pytest

from algorithms.checkpoint import CheckpointError
from algorithms.train import TrainingInterrupted, train
from analysis.snapshot import collect
from studies.first_column.carry import BUDGET, pack, unpack
from tests.helpers import small_hp
from tests.test_checkpoint import assert_same_results, interrupt_at

HP = small_hp("ebp", steps=1200, start_steps=200, eval_every=200, eval_episodes=1,
              diag_every=100, cvae_hidden=16, cvae_q_z="encoder")


def run_dir(results):
    return results / "runs" / "ToyEnv" / "ebp" / BUDGET


def carried_files(study):
    return sorted(p.name for p in (study / "checkpoints" / "ToyEnv" / "ebp" / "seed0").iterdir())


@pytest.fixture(scope="module")
def straight(tmp_path_factory):
    out = tmp_path_factory.mktemp("straight")
    train("ebp", "ToyEnv", [0], HP, out, progress=False, until=1000)
    return out


def test_packed_unpacked_and_resumed_equals_straight(tmp_path, straight):
    first, study, second = tmp_path / "first", tmp_path / "study", tmp_path / "second"
    with pytest.raises(TrainingInterrupted):
        train("ebp", "ToyEnv", [0], HP, run_dir(first), progress=False, until=1000,
              callback=interrupt_at(450))
    collect(first, study)  # the snapshot's copy of the run files
    size = (run_dir(first) / "checkpoint" / "seed0" / "ckpt-000000000450.pt").stat().st_size
    assert pack(first, study) == [f"ToyEnv ebp seed 0: checkpoint at step 450 carried "
                                  f"({size / 2**20:.1f} MiB)"]
    assert carried_files(study) == ["ckpt-000000000450.json", "ckpt-000000000450.pt"]

    lines = unpack(second, study)  # a new machine: its results folder is empty
    assert lines == ["ToyEnv ebp seed 0: restored at step 450; the same train command resumes it"]
    train("ebp", "ToyEnv", [0], HP, run_dir(second), progress=False, until=1000)
    record = json.loads((run_dir(second) / "seed0" / "run.json").read_text())
    assert record["status"] == "paused" and record["resumes"][-1]["step"] == 450
    assert_same_results(straight, run_dir(second), [0])
    # unpacking again leaves the further run alone; packing the paused run drops its carry
    assert "left as it is" in unpack(second, study)[0]
    collect(second, study)
    assert pack(second, study) == ["ToyEnv ebp seed 0: paused; its carried checkpoint removed"]
    assert not (study / "checkpoints" / "ToyEnv" / "ebp" / "seed0").exists()


def test_a_corrupt_carried_checkpoint_is_refused_and_one_behind_its_run_files_resumes(
        tmp_path, straight):
    first, study = tmp_path / "first", tmp_path / "study"
    with pytest.raises(TrainingInterrupted):
        train("ebp", "ToyEnv", [0], HP, run_dir(first), progress=False, until=1000,
              callback=interrupt_at(250))
    collect(first, study)
    pack(first, study)
    pt = study / "checkpoints" / "ToyEnv" / "ebp" / "seed0" / "ckpt-000000000250.pt"
    original = pt.read_bytes()
    data = bytearray(original)
    data[len(data) // 2] ^= 0xFF
    pt.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match="sha256"):
        unpack(tmp_path / "second", study)
    assert not (tmp_path / "second").exists()  # nothing was written before the check
    pt.write_bytes(bytes(data[:100]))
    with pytest.raises(CheckpointError, match="truncated"):
        unpack(tmp_path / "second", study)
    # committed run files past the checkpoint (an earlier run of the seed that went further and
    # lost its checkpoint): the checkpoint is restored without them, and the resume makes the
    # steps after it again, equal to the run made straight
    pt.write_bytes(original)
    first_ahead = tmp_path / "ahead"
    with pytest.raises(TrainingInterrupted):
        train("ebp", "ToyEnv", [0], HP, run_dir(first_ahead), progress=False, until=1000,
              callback=interrupt_at(600))
    collect(first_ahead, study)  # the committed copy now reaches step 600, the carry 250
    second = tmp_path / "second"
    assert unpack(second, study) == [
        "ToyEnv ebp seed 0: restored at step 250; the same train command resumes it (its "
        "committed run files reach step 600: the resume makes the steps after the checkpoint "
        "again)"]
    assert not (run_dir(second) / "seed0").exists()  # no run files of another moment
    train("ebp", "ToyEnv", [0], HP, run_dir(second), progress=False, until=1000)
    record = json.loads((run_dir(second) / "seed0" / "run.json").read_text())
    assert record["status"] == "paused" and record["resumes"][-1]["step"] == 250
    assert_same_results(straight, run_dir(second), [0])


def test_a_running_run_is_not_carried(tmp_path):
    first, study, seen = tmp_path / "first", tmp_path / "study", {}

    def pack_midway(step):
        if step == 300:
            seen["lines"] = pack(first, study)
    train("ebp", "ToyEnv", [0], HP, run_dir(first), progress=False, until=400,
          callback=pack_midway)
    assert seen["lines"] == ["ToyEnv ebp seed 0: running, not carried (stop it with SIGTERM "
                             "first: a stopped run has a checkpoint of its last step)"]
    assert not (study / "checkpoints").exists()
