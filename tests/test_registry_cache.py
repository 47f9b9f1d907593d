"""The built-ins' hyperparameter tables without torch (algorithms/registry.py): the cache holds
exactly what the classes hold, an edited algorithm file makes it stale, and the workflow's plan
(every snakemake start) imports neither torch nor scipy's statistics."""
import json
import shutil
import subprocess
import sys
from pathlib import Path

from algorithms import registry

ROOT = Path(__file__).resolve().parents[1]


def copied_package(tmp_path, monkeypatch) -> Path:
    package = tmp_path / "algorithms"
    package.mkdir()
    for path in registry.PACKAGE.glob("*.py"):
        shutil.copyfile(path, package / path.name)
    monkeypatch.setattr(registry, "PACKAGE", package)
    return package


def test_the_cache_holds_the_classes_tables_with_their_types(tmp_path, monkeypatch):
    copied_package(tmp_path, monkeypatch)
    written = registry._cached_tables()
    path = registry._tables_cache_file()
    assert path.is_file() and set(json.loads(path.read_text())) == set(registry.ALGORITHMS)
    read = registry._cached_tables()  # from the file this time
    for algo in registry.ALGORITHMS:
        live = registry._live_tables(algo)
        assert written[algo] == read[algo] == live, algo
        assert list(read[algo][0]) == list(live[0]), algo  # the order the docs list them in
        for key, entry in live[0].items():  # 1 and 1.0, True and 1 compare equal: types too
            assert [type(x) for x in read[algo][0][key]] == [type(x) for x in entry], (algo, key)


def test_an_edited_algorithm_file_makes_the_cache_stale(tmp_path, monkeypatch):
    package = copied_package(tmp_path, monkeypatch)
    registry._cached_tables()
    before = registry._tables_cache_file()
    with open(package / "td3.py", "a") as f:
        f.write("\n# edited\n")
    after = registry._tables_cache_file()
    assert after != before and not after.exists()
    registry._cached_tables()
    assert after.is_file() and not before.exists()  # the stale one is removed


def test_a_damaged_cache_is_read_from_the_classes_again(tmp_path, monkeypatch):
    copied_package(tmp_path, monkeypatch)
    path = registry._tables_cache_file()
    path.parent.mkdir(parents=True)
    path.write_text('{"td3": {"HYPERPARAMS": [')
    assert registry._cached_tables()["td3"] == registry._live_tables("td3")
    assert json.loads(path.read_text())["td3"]["FORMER_DEFAULTS"] == {}


def test_the_plan_imports_neither_torch_nor_scipy_stats(tmp_path):
    registry._cached_tables()  # the checkout's cache, as the first snakemake start writes it
    code = (
        "import sys\n"
        "from workflow.plan import Plan\n"
        "cfg = {'variants': {'td3': {'algo': 'td3'}, 'ebp': {'algo': 'ebp', 'set': "
        "{'cvae_q_z': 'encoder'}}},\n"
        "       'experiments': {'e': {'variants': ['td3', 'ebp'], 'tasks': ['ToyEnv'], "
        "'seeds': [0], 'budget': {'steps': 100, 'eval_every': 50}}},\n"
        f"       'results': {str(tmp_path / 'results')!r}}}\n"
        "plan = Plan(cfg)\n"
        "assert plan.train_jobs() == 2\n"
        "print(sorted(m for m in ('torch', 'scipy.stats') if m in sys.modules))\n")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.strip() == "[]"
