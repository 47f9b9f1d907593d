import json
import os
import sys
from pathlib import Path

import torch

# One torch thread per process (two threads on two cores measured 25x slower), as in training.
torch.set_num_threads(1)
ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
os.chdir(ROOT)

FILE_SECONDS = ROOT / "tests" / "file_seconds.json"


def pytest_collection_modifyitems(config, items):
    """The longest test files first. make test hands whole files to its workers in this order
    (--dist loadfile --no-loadscope-reorder), so the long end-to-end files start at once and
    the short ones fill the end: longest-processing-time-first. xdist's own order (most tests
    first) left a 100 s file of four tests for the end, on one worker while the other idled.
    The seconds are measured (tests/file_seconds.py); a file not listed goes last. Stable: the
    order within a file, and of files not listed, stays the collection's."""
    try:
        seconds = {str(f): float(s) for f, s in json.loads(FILE_SECONDS.read_text()).items()}
    except (OSError, ValueError, TypeError, AttributeError):
        return  # absent or damaged: a hint only, the collection's order stays
    items.sort(key=lambda item: -seconds.get(item.nodeid.split("::")[0], 0.0))
