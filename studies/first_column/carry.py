"""The study's unfinished runs carried from one machine to the next (README, "Carrying the
checkpoints"): an EBP seed to 200K takes 7-8 hours on one core, longer than one machine may
last, and the results folder with its checkpoints is not in git. So the checkpoint of each run
stopped short of its stage is committed beside the run's small files, and a new machine puts
both back into the results folder, where the same train command resumes the run exactly.

    python -m studies.first_column.carry pack [RESULTS]     stop the runs (SIGTERM) first
    python -m studies.first_column.carry unpack [RESULTS]   before restarting them

pack: the snapshot (studies/first_column/snapshot.py: run files and tables), then the latest
checkpoint of every run stopped by a signal to studies/first_column/checkpoints/<task>/<variant>/
seed<S>/; a carried checkpoint of a run now paused at its stage or finished is removed (it stays
in RESULTS). A run still running is left out, with a line. unpack: each carried checkpoint whose
run RESULTS lacks or has not got as far, after checking its size and sha256 against its record,
with the run's committed files (unless they are past the checkpoint: the resume writes the rows
as of the checkpoint), into RESULTS/runs/<task>/<variant>/steps2000000-eval5000/. A
checkpoint is data only (docs/checkpoint.md, "The file format"): loading one never runs code.
"""
from __future__ import annotations

import shutil
import sys
from pathlib import Path

from algorithms.checkpoint import CheckpointError, CheckpointStore, file_digest, group_folder
from algorithms.io import write_atomic
from analysis.snapshot import RUN_FILES, steps_done
from analysis.status import read_run
from studies.first_column.snapshot import BUDGET, HERE, VARIANTS, snapshot


def carried_folder(out, task, variant, seed) -> Path:
    return Path(out) / "checkpoints" / task / variant / f"seed{seed}"


def checked_latest(folder: Path):
    """The newest checkpoint record of FOLDER with its .pt's size and sha256 verified, or None
    where it holds none; CheckpointError (one line) for a missing, truncated or corrupt file."""
    meta = CheckpointStore(folder).latest_meta()
    if meta is None:
        return None
    path = Path(meta["path"])
    if not path.is_file() or path.stat().st_size != meta["bytes"]:
        raise CheckpointError(f"checkpoint {path} is missing or truncated (record: "
                              f"{meta['bytes']} bytes)")
    if file_digest(path) != meta["sha256"]:
        raise CheckpointError(f"checkpoint {path} is corrupt (sha256 mismatch)")
    return meta


def copy_pair(meta, into: Path) -> None:
    """The checkpoint pair of META into INTO, replacing whatever pairs were there (the .pt
    first, then its record, as CheckpointStore.save: a kill in between leaves no record of it)."""
    data = Path(meta["path"])
    for source in (data, data.with_suffix(".json")):
        with open(source, "rb") as f:
            write_atomic(into / source.name, lambda out: shutil.copyfileobj(f, out), mode="wb")
    CheckpointStore(into).prune(keep=meta["step"])


def seed_folders(results):
    for variant in VARIANTS:
        yield from sorted(Path(results).glob(f"runs/*/{variant}/{BUDGET}/seed*"))


def pack(results="results/paper", out=HERE) -> list[str]:
    """Carry the checkpoint of every stopped run (after the snapshot has copied its files);
    returns one line per run."""
    lines = []
    for run_dir in seed_folders(results):
        task, variant, seed = run_dir.parts[-4], run_dir.parts[-3], int(run_dir.name[4:])
        name, carried = f"{task} {variant} seed {seed}", carried_folder(out, task, variant, seed)
        state = read_run(run_dir)["state"]
        if state in ("paused", "finished"):
            if carried.is_dir():
                shutil.rmtree(carried)
                lines.append(f"{name}: {state}; its carried checkpoint removed")
            continue
        if state != "stopped":
            lines.append(f"{name}: {state}, not carried (stop it with SIGTERM "
                         "first: a stopped run has a checkpoint of its last step)")
            continue
        meta = checked_latest(group_folder(run_dir.parent, [seed]))
        before = CheckpointStore(carried).latest_meta()
        if meta is None:
            lines.append(f"{name}: stopped but has no checkpoint, not carried")
        elif before is not None and before["step"] > meta["step"]:
            lines.append(f"{name}: the carried checkpoint (step {before['step']}) is further "
                         f"than RESULTS' (step {meta['step']}); kept")
        else:
            copy_pair(meta, carried)
            lines.append(f"{name}: checkpoint at step {meta['step']} carried "
                         f"({meta['bytes'] / 2**20:.1f} MiB)")
    return lines


def unpack(results="results/paper", out=HERE) -> list[str]:
    """Each carried checkpoint (checked) and its run's committed files into RESULTS, where
    RESULTS has no run as far along; returns one line per carried checkpoint."""
    lines = []
    for carried in sorted(Path(out).glob("checkpoints/*/*/seed*")):
        task, variant, seed = carried.parts[-3], carried.parts[-2], int(carried.name[4:])
        name = f"{task} {variant} seed {seed}"
        meta = checked_latest(carried)
        if meta is None:
            continue
        committed = Path(out) / "runs" / task / variant / BUDGET / carried.name
        committed_step = steps_done(committed) or 0
        run_dir = Path(results) / "runs" / task / variant / BUDGET / carried.name
        store = group_folder(run_dir.parent, [seed])
        there = CheckpointStore(store).latest_meta()
        reached = max(steps_done(run_dir) or 0, there["step"] if there else 0)
        if reached >= meta["step"]:
            lines.append(f"{name}: RESULTS is at step {reached}, not behind the carried "
                         f"checkpoint (step {meta['step']}); left as it is")
            continue
        if read_run(run_dir)["state"] == "running":
            lines.append(f"{name}: a process may be writing {run_dir} (status running, step "
                         f"{reached}); stop it, then unpack again")
            continue
        # Committed run files past the checkpoint come from an earlier run of the seed whose own
        # checkpoint is lost (or from after the pack): they are not copied, since the resume
        # writes the rows as of its checkpoint and makes the later ones again, the same rows
        # (a restart or resume reproduces a run bit for bit: docs/checkpoint.md).
        ahead = committed_step > meta["step"]
        for file in () if ahead else RUN_FILES:
            if (committed / file).is_file():
                run_dir.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(committed / file, run_dir / file)
        copy_pair(meta, store)
        lines.append(f"{name}: restored at step {meta['step']}; the same train command "
                     "resumes it" + (f" (its committed run files reach step {committed_step}: "
                                     "the resume makes the steps after the checkpoint again)"
                                     if ahead else ""))
    return lines


def main(argv) -> None:
    if not argv or argv[0] not in ("pack", "unpack") or len(argv) > 2:
        sys.exit("usage: python -m studies.first_column.carry pack|unpack [RESULTS] "
                 "(default results/paper)")
    results = argv[1] if len(argv) > 1 else "results/paper"
    if argv[0] == "pack" and not Path(results, "runs").is_dir():
        sys.exit(f"error: {results} has no runs/ folder to pack")
    try:
        if argv[0] == "pack":
            snapshot(results)  # the run files and tables of the same moment as the checkpoints
            lines = pack(results)
        else:
            lines = unpack(results)
    except CheckpointError as error:
        sys.exit(f"error: {error}")
    print("\n".join(lines) if lines else "nothing to carry")


if __name__ == "__main__":
    main(sys.argv[1:])
