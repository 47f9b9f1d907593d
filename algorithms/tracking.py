"""Optional live views of a run: TensorBoard event files and an offline Weights & Biases run
beside each seed's CSVs (README "Watching runs", docs/design.md "Tracking").

    python -m algorithms.train ... --track tensorboard [wandb]     # or train.track in a config
    tensorboard --logdir OUT                                       # OUT/seed{S}/tb/
    wandb sync OUT/seed{S}/wandb/offline-run-*                     # later, from any machine
    python -m algorithms.tracking write OUT [--track ...]          # runs made without it

Each scalar is the value its CSV row holds (the row's text read back as a float): eval/
return_mean and eval/return_std per row of eval.csv, diagnostics/NAME per column of
diagnostics.csv. The CSVs stay the one source the analysis reads; these files are views.

Resume: a process that starts (fresh or from a checkpoint) removes the seed's tb/ and wandb/
folders and writes every row its output holds again before going on. A checkpoint restores the
rows as of the checkpoint and the CSVs are rewritten to them, so rows written after it by a
process killed later (SIGKILL, the OOM killer) are dropped from the views too: no step appears
twice. When a process has ended, the views equal the CSVs; while it runs, a
diagnostics row reaches its view at once and diagnostics.csv at the next evaluation.

W&B runs offline unless WANDB_MODE says otherwise (no login, no network); the package is
imported only when asked for. Tracking is no part of a run's identity: it is no
hyperparameter, so adding or removing it never retrains a run.
"""
import importlib.util
import os
import shutil
import sys
from pathlib import Path

TRACKERS = {  # name: (module imported, package to install)
    "tensorboard": ("tensorboardX", "tensorboardX"),
    "wandb": ("wandb", "wandb"),
}
LOCK = "environment-tracking.lock"
FOLDERS = {"tensorboard": "tb", "wandb": "wandb"}  # inside each seed{S}/


class TrackingError(ValueError):
    """An unknown tracker or one whose package is not installed (one line)."""


def check(names) -> list:
    """The tracker names, checked before any work starts: each known and its package
    importable (found, not imported)."""
    names = list(dict.fromkeys(names or []))
    for name in names:
        if name not in TRACKERS:
            raise TrackingError(f"unknown tracker '{name}': valid are {', '.join(TRACKERS)}")
        module, package = TRACKERS[name]
        if importlib.util.find_spec(module) is None:
            raise TrackingError(f"tracking with {name} needs the package {package}, which is not "
                                f"installed: `make tracking` (pip install -r {LOCK})")
    return names


def eval_scalars(row) -> dict:
    """An eval.csv row [step, return_mean, return_std, returns, wall_s] as scalars."""
    return {"eval/return_mean": float(row[1]), "eval/return_std": float(row[2])}


def diagnostics_scalars(row: dict) -> dict:
    """A diagnostics.csv row {step, NAME: text} as scalars, one per column."""
    return {f"diagnostics/{k}": float(v) for k, v in row.items() if k != "step" and v != ""}


def rows_in_order(eval_rows, diag_rows):
    """(step, scalars) of both files by step, a step's diagnostics before its evaluation (the
    loop's order), so W&B's steps never go back."""
    items = [(int(r[0]), 1, eval_scalars(r)) for r in eval_rows]
    items += [(int(r["step"]), 0, diagnostics_scalars(r)) for r in diag_rows]
    return [(step, scalars) for step, _, scalars in sorted(items, key=lambda i: i[:2])]


class Tracker:
    """The views of one seed folder; log(step, scalars) writes to every one of them."""

    def __init__(self, folder: Path, names, record: dict):
        self.folder, self.sinks = Path(folder), []
        for name in check(names):
            shutil.rmtree(self.folder / FOLDERS[name], ignore_errors=True)  # rewritten below
            self.sinks.append(OPEN[name](self.folder, record))

    def replay(self, eval_rows, diag_rows):
        for step, scalars in rows_in_order(eval_rows, diag_rows):
            self.log(step, scalars, flush=False)
        self.flush()

    def log(self, step, scalars, flush=True):
        for sink in self.sinks:
            sink.log(step, scalars)
        if flush:
            self.flush()

    def flush(self):
        for sink in self.sinks:
            sink.flush()

    def close(self):
        for sink in self.sinks:
            sink.close()
        self.sinks = []


class TensorBoardSink:
    """tensorboardX's writer (no TensorFlow, no tensorboard package needed to write)."""

    def __init__(self, folder, record):
        from tensorboardX import SummaryWriter
        self.writer = SummaryWriter(logdir=str(folder / FOLDERS["tensorboard"]))

    def log(self, step, scalars):
        for tag, value in scalars.items():
            self.writer.add_scalar(tag, value, global_step=step)

    def flush(self):
        self.writer.flush()

    def close(self):
        self.writer.close()


class WandbSink:
    """One offline W&B run per seed, in seed{S}/wandb/ (WANDB_MODE=online to send it live).
    run.finish() returns before W&B's service process has written all of the run's file; the
    process's exit waits for it (wandb's atexit hook), and so does wandb.teardown() for a caller
    that reads the files in the same process."""

    def __init__(self, folder, record):
        import wandb
        name = f"{record.get('algo')} {record.get('task')} seed{record.get('seed')}"
        self.run = wandb.init(
            dir=str(folder), mode=os.environ.get("WANDB_MODE", "offline"),
            project=os.environ.get("WANDB_PROJECT", "ebp-reproduction"),
            name=name, group=str(folder.parent), reinit="create_new",
            config={k: record.get(k) for k in ("algo", "task", "seed", "hyperparams")},
            settings=wandb.Settings(silent=True, console="off", x_disable_stats=True))

    def log(self, step, scalars):
        self.run.log(scalars, step=step)

    def flush(self):
        pass  # the run's own process writes as it receives

    def close(self):
        self.run.finish()


OPEN = {"tensorboard": TensorBoardSink, "wandb": WandbSink}


def start(outputs, names):
    """Opens the views of every SeedOutput and writes the rows each holds (see the module's
    docstring on resume); does nothing without names."""
    if names:
        for output in outputs:
            output.track(Tracker(output.folder, names, output.record))


def stop(outputs):
    for output in outputs:
        output.stop_tracking()


def read_rows(folder: Path):
    """(eval_rows, diag_rows) of a seed folder's CSVs, in SeedOutput's own forms."""
    import csv
    with open(folder / "eval.csv", newline="") as f:
        eval_rows = [row for row in csv.reader(f)][1:]
    diag_rows = []
    if (folder / "diagnostics.csv").is_file():
        with open(folder / "diagnostics.csv", newline="") as f:
            diag_rows = list(csv.DictReader(f))
    return eval_rows, diag_rows


def write_views(roots, names) -> int:
    """The views of every run under roots from its CSVs (runs made without tracking, or whose
    views were removed); a seed whose process is running is left to it. Returns the count."""
    import json
    from algorithms.run_guard import RunFolderBusy, RunLock, seed_lock_name
    names, written = check(names), 0
    for root in map(Path, roots):
        for record_path in sorted(root.glob("**/seed*/run.json")):
            folder = record_path.parent
            if not (folder / "eval.csv").is_file():
                continue
            try:
                record = json.loads(record_path.read_text())
                with RunLock(folder.parent, seed_lock_name(record["seed"])):
                    tracker = Tracker(folder, names, record)
                    try:
                        tracker.replay(*read_rows(folder))
                    finally:
                        tracker.close()
                written += 1
            except RunFolderBusy:
                sys.stderr.write(f"{folder}: being trained; its process writes its own views\n")
            except (OSError, ValueError, KeyError, IndexError) as error:
                sys.stderr.write(f"{folder}: skipped ({type(error).__name__}: {error})\n")
    return written


def asks(args) -> bool:
    """Whether the config that snakemake arguments name (--configfile, else
    config/config.yaml; a later file wins, as in Snakemake) sets train.track."""
    import yaml
    files, taking = [], False
    for arg in args:
        if arg in ("--configfile", "--configfiles"):
            taking = True
        elif arg.startswith("--configfile="):
            files.append(arg.split("=", 1)[1])
        elif taking and not arg.startswith("-"):
            files.append(arg)
        else:
            taking = False
    track = []
    for path in files or ["config/config.yaml"]:
        cfg = yaml.safe_load(Path(path).read_text()) or {}
        track = (cfg.get("train") or {}).get("track", track)
    return bool(track)


USAGE = """usage: python -m algorithms.tracking asks [SNAKEMAKE ARGS]     exit 0 when the config tracks
       python -m algorithms.tracking write DIR... [--track NAME...]  views of finished runs
"""


def main(argv=None) -> int:
    """`asks`: the Makefile installs environment-tracking.lock when it exits 0. `write`: the
    views of runs under DIR from their CSVs (default --track tensorboard)."""
    args = list(sys.argv[1:] if argv is None else argv)
    if args[:1] == ["asks"]:
        return 0 if asks(args[1:]) else 1
    if args[:1] == ["write"] and len(args) > 1:
        roots, names = args[1:], ["tensorboard"]
        if "--track" in roots:
            at = roots.index("--track")
            roots, names = roots[:at], roots[at + 1:]
        try:
            count = write_views(roots, names)
        except TrackingError as error:
            sys.stderr.write(f"error: {error}\n")
            return 1
        sys.stderr.write(f"wrote the {' and '.join(names)} views of {count} seed folder(s)\n")
        return 0
    sys.stderr.write(USAGE)
    return 2


if __name__ == "__main__":
    sys.exit(main())
