"""The warm start of a forked Snakemake's jobs (tests/warm_fork.py, tests/warm_python.py): a job
started through the launcher runs in a fork of the warm process, and what Snakemake sees of it is
what it sees of the real interpreter's run: its output, its exit code, the signals it is sent
(TERM, INT, HUP, QUIT, USR1, USR2) and its end. It is not Snakemake's child, though: a rule's
`benchmark:` file measures the launcher."""
import os
import signal
import subprocess
import sys
import time

import pytest

from tests import warm_fork


@pytest.fixture(scope="module")
def launcher():
    """(launcher path, the environment that names this worker's job server)."""
    address, python = warm_fork._job_server(warm_fork._forkserver(dict(os.environ)))
    assert python, "the launcher cannot run on this machine"
    return python, {**os.environ, warm_fork.JOBS_ENV: address}


def start(launcher, tmp_path, source, *args):
    python, env = launcher
    script = tmp_path / "job.py"
    script.write_text(source)
    return subprocess.Popen([python, str(script), *args], env=env, cwd=tmp_path, text=True,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def test_a_script_job_runs_in_a_fork_with_its_arguments_folder_and_exit_code(launcher, tmp_path):
    source = ("import os, sys\n"
              "print(sys.argv[1:], os.getcwd() == sys.argv[1], os.environ['WARM_FORK_JOBS'] != '')\n"
              "print('torch' in sys.modules, sys.path[0] == os.path.dirname(__file__))\n"
              "sys.stderr.write('to stderr\\n')\n"
              "sys.exit(3)\n")
    out, err = start(launcher, tmp_path, source, str(tmp_path)).communicate(timeout=60)
    # torch is there already: the job is a fork of the warm process, not a fresh interpreter
    assert out.splitlines() == [f"['{tmp_path}'] True True", "True True"]
    assert err == "to stderr\n"
    proc = start(launcher, tmp_path, "raise ValueError('bad')\n")
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 1 and "ValueError: bad" in err


def test_a_signal_to_the_launcher_reaches_the_job_and_it_ends_as_the_job_did(launcher, tmp_path):
    source = ("import signal, sys, time\n"
              "signal.signal(signal.SIGTERM, lambda *_: sys.exit(143))\n"
              "print('ready', flush=True)\n"
              "time.sleep(60)\n")
    proc = start(launcher, tmp_path, source)
    assert proc.stdout.readline() == "ready\n"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == 143  # the job's own handler chose the exit code
    proc = start(launcher, tmp_path, "import time\nprint('ready', flush=True)\ntime.sleep(60)\n")
    assert proc.stdout.readline() == "ready\n"
    proc.send_signal(signal.SIGTERM)
    assert proc.wait(timeout=30) == -signal.SIGTERM  # killed by it, as the launcher then is


def test_a_killed_launcher_takes_its_job_with_it(launcher, tmp_path):
    source = "import os, time\nprint(os.getpid(), flush=True)\ntime.sleep(60)\n"
    proc = start(launcher, tmp_path, source)
    job = int(proc.stdout.readline())
    assert job != proc.pid
    proc.kill()
    proc.wait(timeout=30)
    for _ in range(300):
        try:
            os.kill(job, 0)
        except ProcessLookupError:
            break
        time.sleep(0.1)
    else:
        pytest.fail(f"job {job} outlived its killed launcher")


def test_a_job_may_start_processes_of_its_own(launcher, tmp_path):
    """multiprocessing sees a main process, as in a job `python` started (the server is a
    daemonic child, whose children may not start processes)."""
    source = ("import multiprocessing as mp\n"
              "if __name__ == '__main__':\n"
              "    p = mp.get_context('fork').Process(target=print, args=('child',))\n"
              "    p.start(); p.join()\n"
              "    print(mp.parent_process(), p.exitcode)\n")
    out, err = start(launcher, tmp_path, source).communicate(timeout=60)
    assert out.splitlines() == ["child", "None 0"], err


def test_other_command_lines_go_to_the_real_interpreter(launcher):
    python, env = launcher
    done = subprocess.run([python, "-c", "import sys; print(sys.executable, 'torch' in sys.modules)"],
                          env=env, capture_output=True, text=True, timeout=60)
    assert done.stdout.split() == [sys.executable, "False"]
