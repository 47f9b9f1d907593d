"""tests/file_seconds.py: the seconds of each test file from a JUnit report, and the order that
tests/conftest.py gives the collected tests from them (longest file first, stable)."""
from types import SimpleNamespace

from tests import conftest
from tests.file_seconds import file_seconds

REPORT = """<?xml version="1.0" encoding="utf-8"?>
<testsuites><testsuite name="pytest" tests="4">
<testcase classname="tests.test_stats" name="test_a" time="1.25"/>
<testcase classname="tests.test_stats" name="test_b" time="0.5"/>
<testcase classname="tests.test_plan.TestSomething" name="test_c" time="3.0"/>
<testcase classname="tests.no_such_file" name="test_d" time="9.0"/>
<testcase classname="tests.slurm.test_slurm_profile" name="test_e" time="2.0"/>
<testcase classname="" name="tests/test_broken.py" time="0.1"/>
</testsuite></testsuites>
"""


def test_seconds_are_summed_per_file_and_a_class_belongs_to_its_file(tmp_path):
    report = tmp_path / "junit.xml"
    report.write_text(REPORT)
    table = file_seconds(report)
    assert table == {"tests/test_plan.py": 3.0, "tests/slurm/test_slurm_profile.py": 2.0,
                     "tests/test_stats.py": 1.8}  # 1.75 rounded; a collection error is no file
    assert list(table) == ["tests/test_plan.py", "tests/slurm/test_slurm_profile.py",
                           "tests/test_stats.py"]  # longest first


def test_the_longest_file_goes_first_and_the_order_within_a_file_stays(monkeypatch, tmp_path):
    seconds = tmp_path / "file_seconds.json"
    seconds.write_text('{"tests/b.py": 5.0, "tests/a.py": 1.0}')
    monkeypatch.setattr(conftest, "FILE_SECONDS", seconds)
    ids = ["tests/a.py::x", "tests/a.py::y", "tests/c.py::z", "tests/b.py::w", "tests/b.py::v"]
    items = [SimpleNamespace(nodeid=i) for i in ids]
    conftest.pytest_collection_modifyitems(None, items)
    assert [i.nodeid for i in items] == ["tests/b.py::w", "tests/b.py::v", "tests/a.py::x",
                                         "tests/a.py::y", "tests/c.py::z"]


def test_a_damaged_seconds_file_leaves_the_collections_order(monkeypatch, tmp_path):
    seconds = tmp_path / "file_seconds.json"
    monkeypatch.setattr(conftest, "FILE_SECONDS", seconds)
    ids = ["tests/a.py::x", "tests/b.py::y"]
    for text in ("[1, 2]", '{"tests/b.py": null}', '{"tests/b.py": "x"}', "{not json", ""):
        seconds.write_text(text)
        items = [SimpleNamespace(nodeid=i) for i in ids]
        conftest.pytest_collection_modifyitems(None, items)
        assert [i.nodeid for i in items] == ids, text
