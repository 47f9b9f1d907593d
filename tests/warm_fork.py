"""The tests' `snakemake` and `python -m algorithms.train` starts, forked from one warm process per
test worker.

A `snakemake` process spends about 1.7 of its 2.5 CPU-seconds (a dry run of a small config)
importing Snakemake and collecting its plug-ins, and a training process about 1.3 of its 2.2
importing torch, and a Snakemake job script about 0.6 of its 0.9 importing pandas and
matplotlib: the same work at every start; the tests start Snakemake about 40 times, the training
command about 20, and Snakemake's jobs start about 100 more. Here one multiprocessing forkserver
per test worker imports all of that once (this module, preloaded), and each start is a fork of
it that runs the command's own entry: Snakemake's `main` on the test's arguments (the same
Snakefile and command-line parser), or `algorithms.train` run as `__main__` as `python -m` runs
it; a forked Snakemake's jobs (its train jobs and `script:` jobs, separate processes as always)
start through a launcher that has the job server below fork them the same way. Each start is a
fresh copy of the preloaded process (nothing carries from one test to the next) and a real
process: signals (SIGTERM, SIGKILL) reach it as they reach the command's own, and its exit code
is the command's. Measured in studies/performance/README.md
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
import time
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
    # what the workflow's table and figure scripts import (pandas, matplotlib with Agg, the
    # analysis modules) and the module their preamble unpickles Snakemake's job object with
    import analysis.claims  # noqa: F401
    import analysis.figures  # noqa: F401
    import analysis.tables  # noqa: F401
    import analysis.tidy  # noqa: F401
    import snakemake.script  # noqa: F401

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


def _become(cwd, env):
    """In a fork: the command's environment and folder."""
    os.environ.clear()
    os.environ.update(env)
    os.chdir(cwd)


def _python_main(args, cwd, env):
    """In a fork: `python ARGS` as the interpreter runs them, for ARGS `-m algorithms.train ...`
    or `SCRIPT.py ...` (a Snakemake job's script): the module's folder (`-m`: the working folder)
    first on sys.path, then PYTHONPATH's entries (a plug-in's), the module run as `__main__`."""
    import runpy

    def first_on_path(folder):
        extra = [folder, *filter(None, env.get("PYTHONPATH", "").split(os.pathsep))]
        sys.path[:] = extra + [p for p in sys.path if p not in extra]

    if list(args[:2]) == ["-m", TRAIN_MODULE]:
        sys.argv = [TRAIN_MODULE, *args[2:]]
        first_on_path(cwd)
        runpy.run_module(TRAIN_MODULE, run_name="__main__", alter_sys=True)
    else:
        script = os.path.join(cwd, args[0])
        sys.argv = list(args)
        first_on_path(os.path.dirname(script))
        runpy.run_path(script, run_name="__main__")


def _exit_as_python(run, exit_hooks):
    """Call run() and end this fork as the interpreter ends: exit code 0, SystemExit's code (a
    message printed, 1), or an uncaught exception's traceback and 1; exit_hooks: run the atexit
    hooks first, as a Python process does at its end (a tracker's)."""
    code = 1
    try:
        run()
        code = 0
    except SystemExit as done:
        if done.code is None or isinstance(done.code, int):
            code = done.code or 0
        else:
            print(done.code, file=sys.stderr)
    except BaseException:
        traceback.print_exc()
    finally:
        if exit_hooks:
            atexit._run_exitfuncs()
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


def _main(argv, cwd, env, out, err, python=None):
    """In the fork: a process group of its own (setsid; a timeout kills it with its jobs), the
    test's environment and folder, stdout and stderr into files, then the command's entry.
    python: the interpreter a forked Snakemake's jobs start (sys.executable, which the workflow's
    train rule and Snakemake's `script:` jobs run): the job launcher (tests/warm_python.py)."""
    os.setsid()
    _become(cwd, env)
    for fd, path in ((1, out), (2, err)):
        target = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC)
        os.dup2(target, fd)
        os.close(target)
    if _entry(argv) == "snakemake":
        def snakemake_main():
            from snakemake.cli import main

            sys.argv, sys.executable = argv, python or sys.executable
            main(argv[1:])
        _exit_as_python(snakemake_main, exit_hooks=False)
    _exit_as_python(lambda: _python_main(argv[1:], cwd, env), exit_hooks=True)


# The jobs of a forked Snakemake. Its sys.executable is the launcher (tests/warm_python.py, run
# by the real interpreter without site), which sends its arguments, folder, environment and
# stdin/stdout/stderr over a Unix socket to this test worker's job server, a fork of the warm
# process; the server forks a handler per job, the handler forks the job itself (_python_main)
# and sends back its pid, then its wait status. The launcher forwards the signals it gets to the
# job and ends as the job ended (exit code, or the same signal); a launcher that is killed takes
# its job with it (the handler sees the socket close). Command lines the launcher cannot fork it
# hands to the real interpreter (exec).
JOBS_ENV = "WARM_FORK_JOBS"
_jobs = None


def _as_main_process():
    """In a job: multiprocessing's view of a process `python` started (no parent, no children,
    not daemonic), not that of the server's daemonic child, which may not start processes."""
    import multiprocessing.process as mp_process

    mp_process.current_process()._config["daemon"] = False
    mp_process._parent_process = None
    mp_process._children = set()


def _handle_job(conn):
    """In a fork of the job server: read one job's request, fork the job, send its pid, wait
    for its end (or the launcher's: then kill it) and send its wait status."""
    import json
    import select
    import socket
    import struct

    from tests.warm_python import read_exactly  # a closed socket ends the handler (finally)

    try:
        header, fds, _, _ = socket.recv_fds(conn, 8, 3)
        header += read_exactly(conn, 8 - len(header))
        request = json.loads(read_exactly(conn, struct.unpack("!Q", header)[0]))
        pid = os.fork()
        if pid == 0:
            conn.close()
            for target, fd in enumerate(fds):  # the launcher's stdin, stdout, stderr
                os.dup2(fd, target)
                os.close(fd)

            def job():
                _as_main_process()
                _become(request["cwd"], request["env"])
                _python_main(request["args"], request["cwd"], request["env"])
            _exit_as_python(job, exit_hooks=True)
        for fd in fds:
            os.close(fd)
        try:
            conn.sendall(struct.pack("!i", pid))
        except OSError:  # the launcher is gone before it heard the pid: so is its job
            os.kill(pid, signal.SIGKILL)
            os.waitpid(pid, 0)
            raise
        # the job's end wakes a pidfd (Linux 5.3); elsewhere a look every 50 ms
        try:
            ended = os.pidfd_open(pid)
        except (AttributeError, OSError):
            ended = None
        status = None
        while status is None:
            waits = [conn] if ended is None else [conn, ended]
            ready, _, _ = select.select(waits, [], [], 0.05 if ended is None else None)
            if conn in ready and not conn.recv(1):  # the launcher was killed: so is its job
                os.kill(pid, signal.SIGKILL)
                status = os.waitpid(pid, 0)[1]
            elif ended is None or ended in ready:
                done, status = os.waitpid(pid, os.WNOHANG if ended is None else 0)
                status = status if done else None
        conn.sendall(struct.pack("!i", status))
    finally:
        os._exit(0)


def _serve_jobs(address):
    """The job server: a fork of the warm process that forks a handler per connection; it ends
    with the test worker (its forkserver gone) or when the worker terminates it."""
    import select
    import socket

    signal.signal(signal.SIGCHLD, signal.SIG_IGN)  # the handlers are reaped by the kernel
    forkserver = os.getppid()
    listener = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM)
    listener.bind(address + ".new")
    listener.listen(64)
    os.rename(address + ".new", address)  # its name appears once it listens
    while os.getppid() == forkserver:
        if select.select([listener], [], [], 1.0)[0]:
            conn, _ = listener.accept()
            if os.fork() == 0:
                listener.close()
                signal.signal(signal.SIGCHLD, signal.SIG_DFL)
                _handle_job(conn)
            conn.close()


def _job_server(context):
    """(socket address, launcher path) of this test worker's job server, started once."""
    global _jobs
    if _jobs is None:
        folder = Path(tempfile.mkdtemp(prefix="warm_jobs_"))
        atexit.register(shutil.rmtree, folder, ignore_errors=True)
        address = str(folder / "socket")
        server = context.Process(target=_serve_jobs, args=(address,), daemon=True)
        server.start()
        for _ in range(600):  # listening before any launcher connects
            if os.path.exists(address) or not server.is_alive():
                break
            time.sleep(0.05)
        if not os.path.exists(address):
            raise RuntimeError(f"the job server did not start (exit code {server.exitcode})")
        launcher = folder / "python"
        launcher.write_text(f"#!{sys.executable} -SE\n"
                            + (ROOT / "tests" / "warm_python.py").read_text())
        launcher.chmod(0o755)
        # a launcher that cannot run here (a noexec /tmp, a shebang too long): jobs start cold
        works = subprocess.run([str(launcher), "-c", "0"], capture_output=True, timeout=60)
        _jobs = (address, str(launcher) if works.returncode == 0 else None)
    return _jobs


class Forked:
    """subprocess.Popen's part the tests use (pid, poll, wait, send_signal, communicate,
    returncode) for a forked command; stdout and stderr always captured, as text."""

    def __init__(self, argv, env=None, cwd=None):
        self.args = list(map(str, argv))
        entry = _entry(self.args)  # a command this module cannot fork: ValueError here
        env = dict(os.environ if env is None else env)
        context = _forkserver(env)
        python = None
        if entry == "snakemake":
            env[JOBS_ENV], python = _job_server(context)
        self._tmp = tempfile.TemporaryDirectory(prefix="warm_fork_")
        self._out, self._err = Path(self._tmp.name) / "stdout", Path(self._tmp.name) / "stderr"
        self._process = context.Process(target=_main, args=(
            self.args, str(cwd or os.getcwd()), env, str(self._out), str(self._err), python))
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
