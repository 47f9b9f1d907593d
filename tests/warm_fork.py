"""The tests' `snakemake` and `python -m algorithms.train` starts, forked from one warm process per
test worker.

A `snakemake` process spends about 1.7 of its 2.5 CPU-seconds (a dry run of a small config)
importing Snakemake and collecting its plug-ins, and a training process about 1.3 of its 2.2
importing torch: the same work at every start; the tests start Snakemake about 40 times and the
training command about 20. Here one multiprocessing forkserver per test worker imports all of
that once (this module, preloaded), and each start is a fork of it that runs the command's own
entry: Snakemake's `main` on the test's arguments (the same Snakefile and command-line parser,
its jobs and scripts still separate processes), or `algorithms.train` run as `__main__` as
`python -m` runs it. Each start is a fresh copy of the preloaded process (nothing carries from
one test to the next) and a real process: signals (SIGTERM, SIGKILL) reach it as they reach the
command's own, and its exit code is the command's. Measured in studies/performance/README.md
("The test suite's time"). Only the tests use this; users and CI run the real commands, and the
tests whose subject is the start itself (what a start imports, a sitecustomize acting at start-up)
start real processes.
"""
import atexit
import os
import shutil
import signal
import subprocess
import sys
import tempfile
import traceback
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
TRAIN_MODULE = "algorithms.train"

_no_scontrol = None


def no_scontrol() -> Path:
    """A folder holding a `scontrol` that fails at once, made once per test worker (never in
    the forkserver, whose exit hooks a training fork runs). Importing Snakemake's SLURM executor
    plug-in runs `scontrol show config` (10 s timeout), and where SLURM's client tools are
    installed but no controller answers, every collection of the plug-ins waits 9-10 s for it;
    tests/test_workflow.py's snakemake_env puts this first on PATH, and so does the forkserver's
    start."""
    global _no_scontrol
    if _no_scontrol is None:
        folder = Path(tempfile.mkdtemp(prefix="wf_test_bin_"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        (folder / "scontrol").write_text("#!/bin/sh\nexit 1\n")
        (folder / "scontrol").chmod(0o755)
        _no_scontrol = folder
    return _no_scontrol

if os.environ.get("WARM_FORK_PRELOAD") == "1":
    # the forkserver's preload (multiprocessing imports this module there by name): Snakemake,
    # its executor plug-ins (the SLURM one imports pandas), and what the plan and a training
    # process import (gymnasium through envs; torch), but not algorithms.train itself, which a
    # fork runs as `__main__` as `python -m` does. Only imports: no thread that a fork could
    # break is started (torch starts its pools at its first parallel operation).
    import snakemake.cli  # noqa: F401
    from snakemake_interface_executor_plugins.registry import ExecutorPluginRegistry

    ExecutorPluginRegistry()  # collects the plug-ins once, for every fork
    import torch  # noqa: F401
    import yaml  # noqa: F401

    import envs  # noqa: F401
    import workflow.plan  # noqa: F401

_context = None


def _forkserver(env):
    """The worker's forkserver, started once with `env` (no_scontrol() first on its PATH) and the
    repository importable (Python 3.11's forkserver ignores the parent's sys.path)."""
    global _context
    if _context is None:
        import multiprocessing
        import multiprocessing.forkserver

        context = multiprocessing.get_context("forkserver")
        context.set_forkserver_preload([__name__])
        saved = dict(os.environ)
        try:
            os.environ.clear()
            os.environ.update(env)
            os.environ["WARM_FORK_PRELOAD"] = "1"
            os.environ["PATH"] = os.pathsep.join([str(no_scontrol()), env.get("PATH", "")])
            os.environ["PYTHONPATH"] = os.pathsep.join(
                [str(ROOT), *filter(None, [saved.get("PYTHONPATH")])])
            multiprocessing.forkserver.ensure_running()
        finally:
            os.environ.clear()
            os.environ.update(saved)
        _context = context
    return _context


def _entry(argv):
    """"snakemake" or "train" for a command line this module can fork; ValueError otherwise."""
    if Path(argv[0]).name == "snakemake":
        return "snakemake"
    if list(argv[1:3]) == ["-m", TRAIN_MODULE]:
        return "train"
    raise ValueError(f"warm_fork starts snakemake or `python -m {TRAIN_MODULE}`, not {argv[:3]}")


def _main(argv, cwd, env, out, err):
    """In the fork: a process group of its own (setsid; a timeout kills it with its jobs), the
    test's environment and folder, stdout and stderr into files, then the command's entry."""
    os.setsid()
    os.environ.clear()
    os.environ.update(env)
    os.chdir(cwd)
    for fd, path in ((1, out), (2, err)):
        target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(target, fd)
        os.close(target)
    entry, code = _entry(argv), 1
    try:
        if entry == "snakemake":
            sys.argv = argv
            from snakemake.cli import main
            main(argv[1:])
        else:
            import runpy
            # as `python -m` starts: the folder first, then PYTHONPATH's entries (a plug-in's)
            extra = [cwd, *filter(None, env.get("PYTHONPATH", "").split(os.pathsep))]
            sys.path[:0] = [p for p in extra if p not in sys.path]
            sys.argv = [TRAIN_MODULE, *argv[3:]]
            runpy.run_module(TRAIN_MODULE, run_name="__main__", alter_sys=True)
        code = 0
    except SystemExit as done:  # as the interpreter ends: a message (sys.exit("...")) printed, 1
        if done.code is None or isinstance(done.code, int):
            code = done.code or 0
        else:
            print(done.code, file=sys.stderr)
    except BaseException:  # an uncaught exception: its traceback, exit code 1, as Python's
        traceback.print_exc()
    finally:
        if entry == "train":  # the exit hooks a training process runs at its end (a tracker's)
            atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


class Forked:
    """subprocess.Popen's part the tests use (pid, poll, wait, send_signal, communicate,
    returncode) for a forked command; stdout and stderr always captured, as text."""

    def __init__(self, argv, env=None, cwd=None):
        self.args = list(map(str, argv))
        _entry(self.args)  # a command this module cannot fork: ValueError here, not in the fork
        env = dict(os.environ if env is None else env)
        context = _forkserver(env)
        self._tmp = tempfile.TemporaryDirectory(prefix="warm_fork_")
        self._out, self._err = Path(self._tmp.name) / "stdout", Path(self._tmp.name) / "stderr"
        self._process = context.Process(target=_main, args=(
            self.args, str(cwd or os.getcwd()), env, str(self._out), str(self._err)))
        self._process.start()
        self.pid = self._process.pid
        self.returncode = None

    def poll(self):
        if self.returncode is None and self._process.exitcode is not None:
            self.returncode = self._process.exitcode
        return self.returncode

    def wait(self, timeout=None):
        self._process.join(timeout)
        if self.poll() is None:
            raise subprocess.TimeoutExpired(self.args, timeout)
        return self.returncode

    def send_signal(self, sig):
        if self.poll() is None:
            os.kill(self.pid, sig)

    def kill_group(self):
        try:
            os.killpg(self.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        self._process.join()
        self.poll()

    def communicate(self, timeout=None):
        """(stdout, stderr) once it has ended; TimeoutExpired (it is left running) otherwise."""
        self.wait(timeout)
        out, err = self._out.read_text(), self._err.read_text()
        self._tmp.cleanup()
        return out, err


def run(argv, env=None, timeout=None, cwd=None, check=False):
    """`subprocess.run(argv, capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd,
    check=check)` for a `snakemake` or `python -m algorithms.train` command line, made by a fork
    of the warm process: a CompletedProcess, or subprocess.TimeoutExpired after killing the
    fork's whole process group."""
    process = Forked(argv, env=env, cwd=cwd)
    try:
        process.wait(timeout)
    except subprocess.TimeoutExpired:
        process.kill_group()
        raise
    out, err = process.communicate()
    done = subprocess.CompletedProcess(argv, process.returncode, out, err)
    if check:
        done.check_returncode()
    return done
