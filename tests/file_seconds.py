"""The seconds each test file took, from a JUnit XML report (pytest --junitxml), into
tests/file_seconds.json, the order in which `make test` hands files to its workers (longest
first, tests/conftest.py). Run after a change that moves a file's cost a lot:

    .venv/bin/python -m pytest -q -n 2 --dist loadfile --junitxml=/tmp/junit.xml
    .venv/bin/python -m tests.file_seconds /tmp/junit.xml
"""
import json
import sys
import xml.etree.ElementTree as ET
from collections import defaultdict
from pathlib import Path

from algorithms.io import write_text_atomic

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "tests" / "file_seconds.json"


def file_seconds(report: Path) -> dict:
    """{tests/FILE.py: seconds} summed over its test cases (setup, call and teardown)."""
    seconds = defaultdict(float)
    for case in ET.parse(report).getroot().iter("testcase"):
        module = [part for part in case.get("classname", "").split(".") if part]
        # classname is the module path with dots (a class of tests adds one part; a file that
        # failed to collect has none)
        while module and not (ROOT / Path(*module).with_suffix(".py")).is_file():
            module = module[:-1]
        if module:
            seconds[Path(*module).with_suffix(".py").as_posix()] += float(case.get("time", 0))
    return {f: round(s, 1) for f, s in sorted(seconds.items(), key=lambda kv: -kv[1])}


if __name__ == "__main__":
    if len(sys.argv) != 2:
        sys.exit("usage: python -m tests.file_seconds JUNIT.xml")
    table = file_seconds(Path(sys.argv[1]))
    if not table:
        sys.exit(f"{sys.argv[1]}: no test case of a file under tests/")
    write_text_atomic(OUT, json.dumps(table, indent=1) + "\n")  # the house's one atomic write
    print(f"{OUT.name}: {len(table)} files, {sum(table.values()):.0f} s in all")
