"""The training command line, `python -m algorithms.train` (docs/design.md, docs/checkpoint.md):
arguments checked before any work starts, then algorithms.train.train, and every way it can
end as one line and a documented exit code. The checks import no torch, so a bad command
answers in a quarter of a second, not the two a torch import costs; the trainer comes after."""
import argparse
import errno
import os
import signal
import sys

import envs
from algorithms import registry, tracking
from algorithms.run_guard import FinishedRunConflict, RunFolderBusy
from algorithms.stages import stage_error

EXIT_DIVERGED = 3   # a NaN / inf in a loss or a parameter; run.json status "diverged"
EXIT_CHECKPOINT = 4  # the checkpoint in DIR/checkpoint is unusable (corrupt, another config)
EXIT_REFUSED = 5    # another process holds the folder, or it holds another finished run
EXIT_OS_ERROR = 6   # the operating system refused a write (a file as --out, read-only, full disk)


class OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line."""

    def error(self, message):
        self.exit(2, f"error: {message} (see --help)\n")


def parse_sets(groups):
    """--set may repeat: every KEY=VALUE of every --set, merged. The same key twice with
    different values is an error (the same value twice is harmless)."""
    overrides = {}
    for item in (item for group in groups for item in group):
        key, sep, value = item.partition("=")
        if not sep or not key or not value:
            raise registry.ConfigError(f"malformed --set '{item}': expected key=value")
        if key in overrides and overrides[key] != value:
            raise registry.ConfigError(f"--set gives '{key}' twice: {overrides[key]} and {value}")
        overrides[key] = value
    return overrides


def usable_cores() -> int:
    """The cores this process may run on (a SLURM job's or taskset's share, else all): more
    torch threads than that only oversubscribe, and very many exhaust the machine's threads."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # not Linux
        return os.cpu_count() or 1


def os_error_line(error: OSError) -> str:
    """An operating-system error as one line naming the file, the fault and its errno name."""
    name = errno.errorcode.get(error.errno, "") if error.errno else ""
    where = error.filename or "?"
    text = f"cannot write {where}: {error.strerror or error}" + (f" ({name})" if name else "")
    if error.errno == errno.ENOSPC:
        text += "; free space and rerun the same command: it resumes from the last checkpoint"
    return text


def main(argv=None):
    parser = OneLineParser(prog="python -m algorithms.train",
                           description="Train one algorithm on one task, one or more seeds.",
                           epilog="Your own algorithm: --algo package.module:Class, its folder on "
                                  "PYTHONPATH; the contract (methods, types, when updates start) "
                                  "is docs/own_algorithm.md, an example examples/td3_layernorm.py. "
                                  "Every config key: docs/config.md.")
    parser.add_argument("--algo", required=True,
                        help=f"a built-in ({', '.join(registry.ALGORITHMS)}) or a plug-in "
                             "'package.module:Class' (docs/own_algorithm.md)")
    parser.add_argument("--task", required=True, help="a task id of envs.TASKS")
    parser.add_argument("--seed", type=int, nargs="+", default=[0], help="one or more seeds")
    parser.add_argument("--steps", type=int, help="environment steps (default: the paper's 2M)")
    parser.add_argument("--until", type=int, metavar="STEP",
                        help="pause at this stage (a multiple of eval_every and diag_every) short "
                             "of the budget; a later call with a later stage, or none, goes on "
                             "from it bit-identically (docs/checkpoint.md, 'Stages')")
    parser.add_argument("--track", nargs="+", default=[], metavar="TRACKER",
                        help="also write the eval and diagnostics rows as TensorBoard event files "
                             "(tensorboard: OUT/seed{S}/tb/) and / or an offline W&B run (wandb: "
                             "OUT/seed{S}/wandb/); the CSVs stay the record (algorithms/tracking.py)")
    parser.add_argument("--set", nargs="+", action="append", default=[], metavar="KEY=VALUE",
                        help="override hyperparameters (see the registry); may repeat")
    parser.add_argument("--out", required=True, help="output folder; one seed{S}/ per seed")
    parser.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda")
    parser.add_argument("--threads", type=int, default=1,
                        help="torch threads, at most the usable cores (default 1)")
    parser.add_argument("--fresh", action="store_true",
                        help="discard the checkpoint (and divergence marker) of these seeds, also one "
                             "another seed group left, and start over")
    parser.add_argument("--restart-if-unusable", action="store_true",
                        help="discard an unusable checkpoint (corrupt, truncated, another "
                             "configuration) with a warning and start over, instead of refusing")
    parser.add_argument("--trust-old-checkpoint", action="store_true",
                        help="load a checkpoint of the pickled format of before 2026-12-19 once "
                             "(UNSAFE: unpickling runs code; only one you wrote yourself, never a "
                             "file from anyone else); the run then writes the data-only format")
    parser.add_argument("--diverged-ok", action="store_true",
                        help=f"exit 0 instead of {EXIT_DIVERGED} when the run diverges")
    args = parser.parse_args(argv)
    try:
        overrides = parse_sets(args.set)
        if args.steps is not None:
            if "steps" in overrides:
                raise registry.ConfigError(f"'steps' given both as --steps {args.steps} and "
                                           f"--set steps={overrides['steps']}; give one")
            overrides["steps"] = str(args.steps)
        bad = [s for s in args.seed if not 0 <= s < 2**32]
        if bad:
            raise registry.ConfigError(f"bad seed {bad[0]}: seeds must be in [0, 2**32)")
        hp = registry.resolve(args.algo, overrides)
        if args.task not in envs.TASKS:
            envs.make(args.task, 0)  # raises the one-line unknown-task error
        if len(set(args.seed)) != len(args.seed):
            raise registry.ConfigError(f"repeated seed in --seed {args.seed}")
        if not 1 <= args.threads <= usable_cores():
            raise registry.ConfigError(f"bad --threads {args.threads}: must be in [1, "
                                       f"{usable_cores()}], the cores this process may use")
        if args.until is not None and (problem := stage_error(args.until, hp)) is not None:
            raise registry.ConfigError(problem)
        track = tracking.check(args.track)
    except (registry.ConfigError, ValueError) as error:
        sys.exit(f"error: {error}")
    from algorithms import checkpoint  # torch, only once the command is known to be good
    from algorithms.checkpoint import CheckpointError, TrainingDiverged
    from algorithms.train import TrainingInterrupted, train

    checkpoint.TRUST_PICKLED = args.trust_old_checkpoint
    try:
        train(args.algo, args.task, args.seed, hp, args.out, args.device, args.threads,
              fresh=args.fresh, restart_if_unusable=args.restart_if_unusable, until=args.until,
              track=track)
    except TrainingInterrupted as stop:
        sys.stderr.write(f"{stop}\n")
        sys.exit(stop.exit_code)
    except TrainingDiverged as diverged:
        sys.stderr.write(f"{diverged}\n")
        sys.exit(0 if args.diverged_ok else EXIT_DIVERGED)
    except CheckpointError as error:
        sys.stderr.write(f"error: {error}\n")
        sys.exit(EXIT_CHECKPOINT)
    except (RunFolderBusy, FinishedRunConflict) as error:
        sys.stderr.write(f"error: {error}\n")
        sys.exit(EXIT_REFUSED)
    except OSError as error:
        sys.stderr.write(f"error: {os_error_line(error)}\n")
        sys.exit(EXIT_OS_ERROR)
    except KeyboardInterrupt:  # a second SIGINT: stopped without a new checkpoint
        sys.stderr.write("interrupted twice: stopped at once; the previous checkpoint is kept\n")
        sys.exit(128 + signal.SIGINT)


if __name__ == "__main__":
    main()
