"""The tests' Snakemake starts, forked from one warm process per test worker.

A `snakemake` process spends about 1.7 of its 2.5 CPU-seconds (a dry run of a small config)
importing Snakemake and collecting its plug-ins, the same work at every start; the tests start
it about 40 times. Here one multiprocessing forkserver per test worker imports all of that once
(this module, preloaded), and each start is a fork of it that runs Snakemake's own `main` on
the test's arguments: the same Snakefile, the same command-line parser, its jobs and scripts
still separate processes, each start a fresh copy of the preloaded process (nothing carries
from one test to the next). Measured in studies/performance/README.md ("The test suite's
time"). Only the tests use this; users and CI run the real `snakemake` command.
"""
import os
import signal
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

if os.environ.get("SNAKEMAKE_FORK_PRELOAD") == "1":
    # the forkserver's preload (multiprocessing imports this module there by name): Snakemake,
    # its executor plug-ins (the SLURM one imports pandas), and what the plan imports (gymnasium
    # through envs; torch through a plug-in's module). Only imports: no thread that a fork
    # could break is started (torch starts its pools at its first parallel operation).
    import snakemake.cli  # noqa: F401
    from snakemake_interface_executor_plugins.registry import ExecutorPluginRegistry

    ExecutorPluginRegistry()  # collects the plug-ins once, for every fork
    import torch  # noqa: F401
    import yaml  # noqa: F401

    import envs  # noqa: F401
    import workflow.plan  # noqa: F401

_context = None


def _forkserver(env):
    """The worker's forkserver, started once with `env` (the stub scontrol on PATH) and the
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
            os.environ["SNAKEMAKE_FORK_PRELOAD"] = "1"
            os.environ["PYTHONPATH"] = os.pathsep.join(
                [str(ROOT), *filter(None, [saved.get("PYTHONPATH")])])
            multiprocessing.forkserver.ensure_running()
        finally:
            os.environ.clear()
            os.environ.update(saved)
        _context = context
    return _context


def _main(argv, cwd, env, out, err):
    """In the fork: a process group of its own (setsid; a timeout kills it with its jobs), the test's
    environment and folder, stdout and stderr into files, then Snakemake's main."""
    os.setsid()
    os.environ.clear()
    os.environ.update(env)
    os.chdir(cwd)
    for fd, path in ((1, out), (2, err)):
        target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(target, fd)
        os.close(target)
    sys.argv = argv
    code = 1
    try:
        from snakemake.cli import main
        main(argv[1:])
        code = 0
    except SystemExit as done:  # as the interpreter ends: a message (sys.exit("...")) printed, 1
        if done.code is None or isinstance(done.code, int):
            code = done.code or 0
        else:
            print(done.code, file=sys.stderr)
    finally:
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def run(argv, env, timeout, cwd=None):
    """`subprocess.run(argv, capture_output=True, text=True, timeout=timeout, env=env, cwd=cwd)` for a
    `snakemake` command line, made by a fork of the warm process: a CompletedProcess, or
    subprocess.TimeoutExpired after killing the fork's whole process group."""
    context = _forkserver(env)
    with tempfile.TemporaryDirectory(prefix="snakemake_fork_") as tmp:
        out, err = Path(tmp) / "stdout", Path(tmp) / "stderr"
        process = context.Process(target=_main, args=(list(map(str, argv)), str(cwd or os.getcwd()), env,
                                                      str(out), str(err)))
        process.start()
        process.join(timeout)
        if process.exitcode is None:
            try:
                os.killpg(process.pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
            process.join()
            raise subprocess.TimeoutExpired(argv, timeout)
        return subprocess.CompletedProcess(argv, process.exitcode, out.read_text(),
                                           err.read_text())
