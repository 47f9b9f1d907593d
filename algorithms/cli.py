"""The training command line, `python -m algorithms.train` (docs/design.md, docs/checkpoint.md):
arguments checked before any work starts, then algorithms.train.train, and every way it can
end as one line and a documented exit code."""
import argparse
import errno
import signal
import sys

import envs
from algorithms import registry
from algorithms.checkpoint import CheckpointError
from algorithms.run_guard import FinishedRunConflict, RunFolderBusy
from algorithms.train import (EXIT_CHECKPOINT, EXIT_DIVERGED, TrainingDiverged,
                              TrainingInterrupted, train)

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
                           description="Train one algorithm on one task, one or more seeds.")
    parser.add_argument("--algo", required=True, help=f"one of {', '.join(registry.ALGORITHMS)}")
    parser.add_argument("--task", required=True, help="a task id of envs.TASKS")
    parser.add_argument("--seed", type=int, nargs="+", default=[0], help="one or more seeds")
    parser.add_argument("--steps", type=int, help="environment steps (default: the paper's 2M)")
    parser.add_argument("--set", nargs="+", action="append", default=[], metavar="KEY=VALUE",
                        help="override hyperparameters (see the registry); may repeat")
    parser.add_argument("--out", required=True, help="output folder; one seed{S}/ per seed")
    parser.add_argument("--device", default="auto", help="auto (CUDA when present), cpu, cuda")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--fresh", action="store_true",
                        help="discard the checkpoint (and divergence marker) of these seeds, also one "
                             "another seed group left, and start over")
    parser.add_argument("--restart-if-unusable", action="store_true",
                        help="discard an unusable checkpoint (corrupt, truncated, another "
                             "configuration) with a warning and start over, instead of refusing")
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
        if args.threads < 1:
            raise registry.ConfigError("--threads must be >= 1")
        for key in ("checkpoint_every", "debug_nan_at_step"):
            if hp[key] < 0:
                raise registry.ConfigError(f"bad value {hp[key]} for '{key}': must be >= 0")
    except (registry.ConfigError, ValueError) as error:
        sys.exit(f"error: {error}")
    try:
        train(args.algo, args.task, args.seed, hp, args.out, args.device, args.threads,
              fresh=args.fresh, restart_if_unusable=args.restart_if_unusable)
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
