"""What a training process pays before and around its first update, in fresh processes
(wall clock, medians over interleaved repetitions): the import of torch, the import of
torch._dynamo that torch.optim's first call makes unless nets._optimizer_methods_eager and
FusedAdam's first step avoid it, and a tiny TD3 run (ToyEnv, 600 steps, hidden 16) as the code
is against the same run in a process that loads torch._dynamo first (what it cost before);
and a refused command (`python -m algorithms.train` with a bad value) as the code is, whose
checks come before any torch import, against the same with torch imported first (before).

    python studies/performance/process_start.py [--repeats 5]
"""
import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
TINY = ("['--algo', 'td3', '--task', 'ToyEnv', '--seed', '0', '--steps', '600', '--out', OUT, "
        "'--set', 'hidden=16', 'batch_size=8', 'eval_episodes=1', 'start_steps=50', "
        "'eval_every=300']")
REFUSED = ("import runpy, sys\nsys.argv = ['train', '--algo', 'td3', '--task', 'Hopper-v5', "
           "'--set', 'tau=-1', '--out', OUT]\ntry:\n    runpy.run_module('algorithms.train', "
           "run_name='__main__')\nexcept SystemExit as stop:\n    assert stop.code != 0\n")
CASES = {
    "import torch": "import torch",
    "import torch, torch._dynamo": "import torch, torch._dynamo",
    "tiny TD3 run (as the code is)": f"from algorithms.cli import main; main({TINY})",
    "tiny TD3 run, torch._dynamo loaded first": "import torch._dynamo\n"
                                               f"from algorithms.cli import main; main({TINY})",
    "refused command (as the code is)": REFUSED,
    "refused command, torch imported first": f"import torch\n{REFUSED}",
}


def wall(code: str) -> float:
    with tempfile.TemporaryDirectory() as out:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-c", f"OUT = {out!r}\n{code}"], cwd=ROOT, check=True,
                       capture_output=True)
        return time.perf_counter() - start


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    times = {name: [] for name in CASES}
    for _ in range(args.repeats):  # round robin: a noisy neighbour hits every case alike
        for name, code in CASES.items():
            times[name].append(wall(code))
    print(f"fresh processes, wall clock, median of {args.repeats} (min-max):")
    for name, ts in times.items():
        print(f"  {name:44s} {statistics.median(ts):6.2f} s  ({min(ts):.2f}-{max(ts):.2f})")
    now = statistics.median(times["tiny TD3 run (as the code is)"])
    before = statistics.median(times["tiny TD3 run, torch._dynamo loaded first"])
    print(f"tiny run: {before - now:.2f} s saved, {before / now:.2f}x")
    now = statistics.median(times["refused command (as the code is)"])
    before = statistics.median(times["refused command, torch imported first"])
    print(f"refused command: {before - now:.2f} s saved, {before / now:.2f}x")


if __name__ == "__main__":
    main()
