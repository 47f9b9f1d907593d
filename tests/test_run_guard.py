"""No finished result lost (docs/checkpoint.md, "Protection"): a finished run is never retrained
or overwritten by accident, one writer per folder, partial checkpoints refused, every range
checked before work, repeated --set merged, operating-system errors in one line, status
"failed" on a caught error, files readable by the group. Fault-injection style, real runs."""
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from algorithms import checkpoint as ckpt
from algorithms import cli, registry
from algorithms import train as train_module
from algorithms.run_guard import RunFolderBusy, RunLock, seed_lock_name
from algorithms.train import train

REPO = Path(__file__).resolve().parents[1]
SETS = {"hidden": 16, "batch_size": 8, "start_steps": 50, "eval_every": 100, "eval_episodes": 1,
        "diag_every": 50, "checkpoint_every": 100}


def args(out, algo="td3", steps=200, seeds=("0",), **extra):
    sets = {**SETS, **extra}
    return ["--algo", algo, "--task", "ToyEnv", "--seed", *seeds, "--steps", str(steps), "--out",
            str(out), "--set", *[f"{k}={v}" for k, v in sets.items()]]


def snapshot(folder):
    """{relative path: bytes} of every file under folder (the lock file aside)."""
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(Path(folder).rglob("*"))
            if p.is_file() and not p.name.endswith(".lock")}


def run_cli(argv, capsys):
    with pytest.raises(SystemExit) as code:
        cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    if isinstance(code.value.code, str):  # sys.exit("error: ...") prints it and exits 1
        return 1, [code.value.code]
    return code.value.code, err


# ---- 1. a finished run is protected ------------------------------------------------------------
def test_the_same_command_on_a_finished_run_is_a_no_op(tmp_path, capsys):
    cli.main(args(tmp_path))
    before = snapshot(tmp_path)
    capsys.readouterr()
    cli.main(args(tmp_path))  # returns normally: exit 0
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "already finished" in err[0]
    assert snapshot(tmp_path) == before


@pytest.mark.parametrize("change", [["--algo", "sac"], ["--steps", "300"],
                                    ["--set", "tau=0.01"]])
def test_another_configuration_is_refused_and_the_files_stay(tmp_path, capsys, change):
    cli.main(args(tmp_path))
    before = snapshot(tmp_path)
    capsys.readouterr()  # the first run's own lines (its start line)
    argv = args(tmp_path)
    if change[0] == "--algo":
        argv[1] = "sac"
    elif change[0] == "--steps":
        argv[argv.index("--steps") + 1] = "300"
    else:
        argv += change
    code, err = run_cli(argv, capsys)
    assert code == cli.EXIT_REFUSED and len(err) == 1
    assert "finished run of another configuration" in err[0] and "--fresh" in err[0]
    assert snapshot(tmp_path) == before


def test_fresh_keeps_the_old_files_until_the_first_evaluation(tmp_path, monkeypatch, capsys):
    cli.main(args(tmp_path))
    before = {k: v for k, v in snapshot(tmp_path).items() if k.startswith("seed0")}
    real = train_module.evaluate

    def killed_in_the_first_evaluation(*a, **k):
        raise KeyboardInterrupt
    monkeypatch.setattr(train_module, "evaluate", killed_in_the_first_evaluation)
    with pytest.raises(SystemExit):
        cli.main(args(tmp_path, algo="ddpg") + ["--fresh"])
    after = {k: v for k, v in snapshot(tmp_path).items() if k.startswith("seed0")}
    assert after == before                       # the finished TD3 run is still whole
    monkeypatch.setattr(train_module, "evaluate", real)
    cli.main(args(tmp_path, algo="ddpg") + ["--fresh"])
    record = json.loads((tmp_path / "seed0" / "run.json").read_text())
    assert record["algo"] == "ddpg" and record["status"] == "finished"
    assert not (tmp_path / "seed0" / "value_profile.csv").read_bytes() == \
        before["seed0/value_profile.csv"]          # the new run wrote its own profile


def test_only_the_unfinished_seeds_train(tmp_path, capsys):
    cli.main(args(tmp_path, seeds=("0",)))
    seed0 = snapshot(tmp_path / "seed0")
    capsys.readouterr()
    cli.main(args(tmp_path, seeds=("0", "1")))
    assert "seed(s) 0 already finished" in capsys.readouterr().err
    assert snapshot(tmp_path / "seed0") == seed0
    assert json.loads((tmp_path / "seed1" / "run.json").read_text())["status"] == "finished"


def test_a_partial_checkpoint_is_refused(tmp_path, capsys):
    with pytest.raises(train_module.TrainingInterrupted):
        hp = registry.resolve("td3", {**SETS, "steps": 400})
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False,
              callback=lambda step: step == 150 and os.kill(os.getpid(), signal.SIGTERM))
    (ckpt.group_folder(tmp_path, [0]) / "ckpt-000000000150.json").unlink()  # the record is lost
    code, err = run_cli(args(tmp_path, steps=400), capsys)
    assert code == cli.EXIT_CHECKPOINT and len(err) == 1
    assert "partial checkpoint" in err[0] and "ckpt-000000000150.pt" in err[0]
    assert (ckpt.group_folder(tmp_path, [0]) / "ckpt-000000000150.pt").is_file()  # not discarded


# ---- 2. one writer per folder ------------------------------------------------------------------
HOLD = textwrap.dedent("""
    import sys, time
    sys.path.insert(0, {repo!r})
    from algorithms.run_guard import RunLock, seed_lock_name
    lock = RunLock({folder!r}, seed_lock_name(0)).acquire()
    print("held", flush=True)
    time.sleep(120)
""")


def test_a_second_writer_is_refused_and_sigkill_leaves_no_stale_lock(tmp_path, capsys):
    holder = subprocess.Popen([sys.executable, "-c", HOLD.format(repo=str(REPO),
                                                                 folder=str(tmp_path))],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(RunFolderBusy, match=f"process {holder.pid}"):
            RunLock(tmp_path, seed_lock_name(0)).acquire()
        code, err = run_cli(args(tmp_path), capsys)
        assert code == cli.EXIT_REFUSED and len(err) == 1 and str(holder.pid) in err[0]
        assert not (tmp_path / "seed0").exists()   # nothing was written
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()
    RunLock(tmp_path, seed_lock_name(0)).acquire().release()  # the kernel dropped the dead lock
    cli.main(args(tmp_path))



def test_other_seeds_train_into_the_same_folder_while_one_is_held(tmp_path, capsys):
    """The workflow's seeds_per_job = 1 runs every seed of a run as its own process with the
    same --out: a process holding seed 0 must not refuse seed 1 (it did, exit 5, when the lock
    was one per folder)."""
    holder = subprocess.Popen([sys.executable, "-c", HOLD.format(repo=str(REPO),
                                                                 folder=str(tmp_path))],
                              stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        cli.main(args(tmp_path, seeds=("1",)))
        assert json.loads((tmp_path / "seed1" / "run.json").read_text())["status"] == "finished"
        code, err = run_cli(args(tmp_path, seeds=("0", "1")), capsys)  # seed 0 is still held
        assert code == cli.EXIT_REFUSED and str(holder.pid) in err[-1]
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()


def test_each_seed_group_keeps_its_own_checkpoint(tmp_path):
    """Seed 0 stopped at 150, seed 1 trained to the end in the same folder meanwhile: seed 0
    resumes from its own checkpoint at 150 (one shared checkpoint/ was seed 1's to refuse or
    delete)."""
    hp = registry.resolve("td3", {**SETS, "steps": 400})
    with pytest.raises(train_module.TrainingInterrupted):
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False,
              callback=lambda step: step == 150 and os.kill(os.getpid(), signal.SIGTERM))
    train("td3", "ToyEnv", [1], hp, tmp_path, progress=False)
    assert not ckpt.group_folder(tmp_path, [1]).exists()          # removed when it finished
    assert (ckpt.group_folder(tmp_path, [0]) / "ckpt-000000000150.pt").is_file()
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)
    record = json.loads((tmp_path / "seed0" / "run.json").read_text())
    assert record["status"] == "finished" and [r["step"] for r in record["resumes"]] == [150]
    assert not list((tmp_path / "checkpoint").iterdir())


def test_a_checkpoint_of_the_flat_layout_is_adopted_by_its_own_seeds(tmp_path, capsys):
    """Checkpoints written before the per-group folders lay directly in checkpoint/: the
    process of the same seeds moves them into its folder and resumes; another seed leaves
    them alone."""
    hp = registry.resolve("td3", {**SETS, "steps": 400})
    with pytest.raises(train_module.TrainingInterrupted):
        train("td3", "ToyEnv", [0], hp, tmp_path, progress=False,
              callback=lambda step: step == 150 and os.kill(os.getpid(), signal.SIGTERM))
    group = ckpt.group_folder(tmp_path, [0])
    for path in group.iterdir():
        path.rename(tmp_path / "checkpoint" / path.name)
    group.rmdir()
    flat = sorted(p.name for p in (tmp_path / "checkpoint").iterdir())
    assert not ckpt.adopt_flat_checkpoint(tmp_path, ckpt.group_folder(tmp_path, [1]), [1])
    assert sorted(p.name for p in (tmp_path / "checkpoint").iterdir()) == flat
    capsys.readouterr()
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)
    assert "moved the checkpoint of seeds [0]" in capsys.readouterr().err
    record = json.loads((tmp_path / "seed0" / "run.json").read_text())
    assert record["status"] == "finished" and [r["step"] for r in record["resumes"]] == [150]


def test_flat_leftovers_fresh_and_an_old_code_lock(tmp_path, capsys):
    """A temporary file of an interrupted save in the flat checkpoint/ is nobody's checkpoint;
    a flat DIVERGED.json goes with its seeds; --fresh of overlapping seeds discards another
    group's checkpoint; a process of the old code (DIR/.lock exclusive) keeps new ones out."""
    hp = registry.resolve("td3", {**SETS, "steps": 200})
    flat = tmp_path / "checkpoint"
    flat.mkdir()
    (flat / ".ckpt-000000000100.pt.tmp").write_bytes(b"half a save")
    train("td3", "ToyEnv", [0], hp, tmp_path, progress=False)       # not refused
    (flat / ckpt.DIVERGED_MARKER).write_text(json.dumps(
        {"message": "diverged at step 100", "config": train_module.run_config(
            "td3", "ToyEnv", [1], hp)}))
    with pytest.raises(train_module.TrainingDiverged):                  # adopted, reported again
        train("td3", "ToyEnv", [1], hp, tmp_path, progress=False)
    assert (ckpt.group_folder(tmp_path, [1]) / ckpt.DIVERGED_MARKER).is_file()
    with pytest.raises(train_module.CheckpointError, match=r"seed\(s\) \[1\]"):
        train("td3", "ToyEnv", [1, 2], hp, tmp_path, progress=False)
    train("td3", "ToyEnv", [1, 2], hp, tmp_path, progress=False, fresh=True)
    assert not ckpt.group_folder(tmp_path, [1]).exists()
    assert json.loads((tmp_path / "seed2" / "run.json").read_text())["status"] == "finished"

    holder = subprocess.Popen([sys.executable, "-c", HOLD.replace(
        ", seed_lock_name(0)", "").format(repo=str(REPO), folder=str(tmp_path))],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        code, err = run_cli(args(tmp_path, seeds=("3",)), capsys)
        assert code == cli.EXIT_REFUSED and str(holder.pid) in err[-1]
        assert not (tmp_path / "seed3").exists()
    finally:
        holder.send_signal(signal.SIGKILL)
        holder.wait()

# ---- 3. --set repeats --------------------------------------------------------------------------
def test_repeated_set_merges_and_conflicts_are_errors(tmp_path, capsys):
    assert cli.parse_sets([["hidden=64", "batch_size=64"], ["tau=0.01"]]) == \
        {"hidden": "64", "batch_size": "64", "tau": "0.01"}
    assert cli.parse_sets([["tau=0.01"], ["tau=0.01"]]) == {"tau": "0.01"}
    with pytest.raises(registry.ConfigError, match="'tau' twice"):
        cli.parse_sets([["tau=0.01"], ["tau=0.02"]])
    cli.main(args(tmp_path) + ["--set", "tau=0.01"])
    record = json.loads((tmp_path / "seed0" / "run.json").read_text())
    assert record["hyperparams"]["tau"] == 0.01 and record["hyperparams"]["hidden"] == 16
    code, err = run_cli(args(tmp_path / "b") + ["--set", "steps=5000"], capsys)
    assert code == 1 and "'steps' given both" in err[0]


# ---- 4. every range, before anything is written ------------------------------------------------
OUT_OF_RANGE = {
    "td3": {"hidden": "0", "tau": "1.5", "gamma": "1", "policy_freq": "0", "expl_noise": "-0.1"},
    "ddpg": {"batch_size": "0", "start_steps": "-1"},
    "sac": {"init_alpha": "0", "alpha_lr": "-1e-3"},
    "bac": {"expectile": "1", "bee_lambda": "1.5"},
    "alh": {"train_every": "0", "norm_eps": "0"},
    "nnpg": {"nn_buffer_size": "0", "decay_rate": "0"},
    "ebp_ddpg": {"alpha": "-1", "H": "0"},
    "ebp": {"H": "0", "alpha": "-1", "kl_weight": "-0.5", "prior_z_clip": "0", "mu": "-1"},
}


def test_every_default_lies_in_its_declared_range():
    for algo in registry.ALGORITHMS:
        for key, entry in registry.defaults(algo).items():
            constraint = registry.valid_values(entry)
            assert constraint is not None or isinstance(entry[0], bool), (algo, key)
            registry.check_value(key, entry[0], constraint)


@pytest.mark.parametrize("algo", sorted(OUT_OF_RANGE))
def test_out_of_range_values_are_refused_in_one_line(algo, tmp_path, capsys):
    for key, value in {**OUT_OF_RANGE[algo], "buffer_size": "0", "eval_episodes": "0",
                       "reward_noise": "2"}.items():
        out = tmp_path / key
        code, err = run_cli(args(out, algo=algo, **{key: value}), capsys)
        assert code == 1 and len(err) == 1 and f"'{key}'" in err[0] and "must be" in err[0], err
        assert not out.exists()
    code, err = run_cli(args(tmp_path / "s", algo=algo, seeds=("-1",)), capsys)
    assert code == 1 and "bad seed -1" in err[0]


# ---- 5. operating-system errors ----------------------------------------------------------------
def test_out_that_is_a_file_is_one_line(tmp_path, capsys):
    target = tmp_path / "a_file"
    target.write_text("keep me")
    code, err = run_cli(args(target), capsys)
    assert code == cli.EXIT_OS_ERROR and len(err) == 1 and "is a file" in err[0]
    assert target.read_text() == "keep me"


def _mount_tmpfs(folder, options):
    if os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root")
    folder.mkdir()
    done = subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                          capture_output=True)
    if done.returncode:
        pytest.skip(f"cannot mount a tmpfs here: {done.stderr.decode().strip()}")


def test_read_only_out_is_one_line(tmp_path, capsys):
    ro = tmp_path / "ro"
    _mount_tmpfs(ro, "size=1m,ro")
    try:
        code, err = run_cli(args(ro / "run"), capsys)
        assert code == cli.EXIT_OS_ERROR and len(err) == 1 and "EROFS" in err[0]
    finally:
        subprocess.run(["umount", str(ro)])


def test_a_full_disk_is_named_and_the_run_resumes_once_space_is_freed(tmp_path, capsys):
    disk = tmp_path / "disk"
    _mount_tmpfs(disk, "size=4m")
    try:
        out, filler = disk / "run", disk / "filler"

        def fill_the_disk(step):  # after the first checkpoint (step 100), the disk fills up
            if step == 150:
                with open(filler, "wb") as f:
                    try:
                        while True:
                            f.write(b"\0" * 65536)
                    except OSError:
                        pass
        hp = registry.resolve("td3", {**SETS, "steps": 300})
        with pytest.raises(OSError) as info:
            train("td3", "ToyEnv", [0], hp, out, progress=False, callback=fill_the_disk)
        assert "ENOSPC" in cli.os_error_line(info.value) and str(disk) in str(info.value.filename)
        record = json.loads((out / "seed0" / "run.json").read_text())
        assert record["status"] == "failed" and "No space left" in record["error"]
        assert sorted(p.name for p in ckpt.group_folder(out, [0]).iterdir()) == \
            ["ckpt-000000000100.json", "ckpt-000000000100.pt"]   # the previous one, intact
        filler.unlink()
        cli.main(args(out, steps=300))                             # resumes from step 100
        record = json.loads((out / "seed0" / "run.json").read_text())
        assert record["status"] == "finished" and record["resumes"][0]["step"] == 100
    finally:
        subprocess.run(["umount", str(disk)])


# ---- a caught error leaves "failed", never "running" -------------------------------------------
def test_an_exception_in_an_update_leaves_status_failed(tmp_path, monkeypatch):
    from algorithms.td3 import TD3

    def broken(self, batch, step):
        raise RuntimeError("boom\nsecond line")
    monkeypatch.setattr(TD3, "update", broken)
    with pytest.raises(RuntimeError):
        train("td3", "ToyEnv", [0], registry.resolve("td3", {**SETS, "steps": 100}), tmp_path,
              progress=False)
    record = json.loads((tmp_path / "seed0" / "run.json").read_text())
    assert record["status"] == "failed" and record["error"] == "RuntimeError: boom second line"


# ---- 7. files respect the umask ----------------------------------------------------------------
@pytest.mark.parametrize("mask, mode", [(0o022, 0o644), (0o002, 0o664)])
def test_output_files_respect_the_umask(tmp_path, mask, mode):
    old = os.umask(mask)
    try:
        train("td3", "ToyEnv", [0], registry.resolve("td3", {**SETS, "steps": 100,
                                                             "keep_checkpoint": "true"}),
              tmp_path, progress=False)
    finally:
        os.umask(old)
    files = [p for p in tmp_path.rglob("*") if p.is_file() and not p.name.endswith(".lock")]
    assert len(files) >= 5
    for path in files:
        assert path.stat().st_mode & 0o777 == mode, path


def test_lock_file_names_the_holder_while_held(tmp_path):
    with RunLock(tmp_path) as lock:
        assert lock.holder() == os.getpid()
    time.sleep(0)
