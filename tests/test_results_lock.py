"""One workflow per results folder (workflow/results_lock.py), in-process: a second process is
refused in one message naming the holder, and the lock goes with the process that held it."""
import os
import subprocess
import sys
from pathlib import Path

import pytest

from workflow import results_lock

ROOT = Path(__file__).resolve().parent.parent
TRY_HOLD = ("import sys; from workflow import results_lock\n"
            "try:\n    results_lock.hold(sys.argv[1])\n"
            "except results_lock.ResultsInUse as err:\n    sys.exit(str(err))\n")


def hold_in_another_process(folder):
    return subprocess.run([sys.executable, "-c", TRY_HOLD, str(folder)], cwd=ROOT,
                          capture_output=True, text=True, timeout=60)


def test_a_held_folder_refuses_another_process_and_names_the_holder(tmp_path):
    folder = tmp_path / "results"
    lock = results_lock.hold(folder)  # creates the folder
    try:
        second = hold_in_another_process(folder)
        # read only now: closing any file of it drops this process's POSIX lock
        holder = lock.read_text()
    finally:
        results_lock._HELD.pop().close()  # as the process's end would
    assert holder.startswith(f"pid {os.getpid()} on ")
    assert f"working directory {Path.cwd()}, since " in holder
    assert second.returncode == 1
    assert second.stderr == (f"results folder {folder.resolve()} is in use by another "
                             f"Snakemake ({holder.strip()}); nothing was started. Wait for it "
                             "to end, or give this workflow another `results:` "
                             "(docs/workflow.md)\n")
    assert hold_in_another_process(folder).returncode == 0  # free again: the next one holds it


def test_the_lock_goes_with_its_process_however_it_ends(tmp_path):
    """A process that holds the lock and is killed (SIGKILL: no cleanup of its own) leaves its
    holder line behind, and no lock: this process takes it."""
    holder = subprocess.Popen(
        [sys.executable, "-c", "import sys, time; from workflow import results_lock\n"
         "results_lock.hold(sys.argv[1]); print('held', flush=True); time.sleep(60)",
         str(tmp_path)], cwd=ROOT, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline() == "held\n"
        with pytest.raises(results_lock.ResultsInUse, match=f"pid {holder.pid} on "):
            results_lock.hold(tmp_path)
    finally:
        holder.kill()
        holder.wait(timeout=60)
        holder.stdout.close()
    lock = results_lock.hold(tmp_path)
    try:
        assert lock.read_text().startswith(f"pid {os.getpid()} on ")  # the new holder, alone
    finally:
        results_lock._HELD.pop().close()
