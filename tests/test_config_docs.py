"""docs/config.md: generated from the schema and the registry, and its example configs run as
printed; built-in algorithms and plug-ins usable as variants without a definition."""
import shlex
import subprocess
import sys

import pytest
import yaml

from tests import warm_fork
from tests.test_workflow import ENV, ROOT, SNAKEMAKE, job_counts, snakemake

DOC = ROOT / "docs" / "config.md"


def test_committed_reference_equals_the_generated_one():
    generated = subprocess.run([sys.executable, "-m", "workflow.scripts.config_reference"],
                               cwd=ROOT, capture_output=True, text=True, check=True).stdout
    assert DOC.read_text() == generated, (
        "docs/config.md is stale: python -m workflow.scripts.config_reference > docs/config.md")


def test_reference_lists_every_schema_key_and_every_loop_and_algorithm_key():
    from algorithms import registry

    text = DOC.read_text()
    schema = yaml.safe_load((ROOT / "workflow/schemas/config.schema.yaml").read_text())
    for key in schema["properties"]:
        assert f"| `{key}` |" in text
    for key in ("train.set", "variants.<name>.set", "experiments.<name>.budget.steps",
                "experiments.<name>.budget.eval_every"):
        assert f"| `{key}` |" in text
    for key in registry.LOOP_HYPERPARAMS:
        assert f"| `{key}` |" in text
    for algo in registry.ALGORITHMS:
        assert f"(`algo: {algo}`;" in text


def printed_dry_runs():
    """The `.venv/bin/snakemake -n ...` lines of docs/config.md, as printed."""
    return [line for line in DOC.read_text().splitlines()
            if line.startswith(".venv/bin/snakemake -n ")]


def test_each_example_config_dry_runs_exactly_as_printed():
    lines = printed_dry_runs()
    assert [shlex.split(x)[-1] for x in lines] == ["config/examples/laptop_two_variants.yaml",
                                                   "config/examples/plugin_beside_builtins.yaml"]
    for line in lines:
        # the only change: the venv's snakemake wherever this test's venv lives
        argv = [str(SNAKEMAKE)] + shlex.split(line)[1:]
        result = warm_fork.run(argv, env=ENV, timeout=300, cwd=ROOT)
        assert result.returncode == 0, f"{line}\n{result.stdout[-2000:]}{result.stderr[-2000:]}"
        assert "This was a dry-run" in result.stdout
        cfg = yaml.safe_load((ROOT / shlex.split(line)[-1]).read_text())
        if not (ROOT / cfg["results"]).exists():  # a fresh checkout: every run is to train
            runs = sum(len(e["variants"]) * len(e["tasks"]) * len(e["seeds"])
                       for e in cfg["experiments"].values())
            assert job_counts(result.stdout)["train"] == runs // cfg["train"]["seeds_per_job"]


def test_the_first_config_of_the_reference_dry_runs(tmp_path):
    text = DOC.read_text()
    block = text.split("```yaml\n", 1)[1].split("```", 1)[0]
    result = _dry_run(tmp_path, yaml.safe_load(block))
    assert result.returncode == 0, result.stderr[-2000:]
    assert job_counts(result.stdout)["train"] == 9  # 3 variants x 1 task x 3 seeds


def _dry_run(tmp_path, cfg, *extra):
    path = tmp_path / "config.yaml"
    path.write_text(yaml.safe_dump(cfg, sort_keys=False))
    return snakemake("all", "-n", "-p", "--cores", "1", f"--configfile={path}", *extra,
                     workdir=tmp_path / "wd")


def test_builtin_and_plugin_names_need_no_variant_definition(tmp_path):
    cfg = {"plugins": ["examples"], "train": {"set": {"hidden": 32}},
           "experiments": {"e": {"variants": ["td3", "td3_layernorm:TD3LayerNorm"],
                                 "tasks": ["Hopper-v5"], "seeds": [0, 1],
                                 "budget": {"steps": 100, "eval_every": 50}}}}
    result = _dry_run(tmp_path, cfg)
    assert result.returncode == 0, result.stderr[-2000:]
    assert job_counts(result.stdout)["train"] == 4
    commands = [line for line in result.stdout.splitlines() if "-m algorithms.train" in line]
    assert sum("--algo td3 " in c for c in commands) == 2
    assert sum("--algo td3_layernorm:TD3LayerNorm " in c for c in commands) == 2
    assert all("hidden=32" in c for c in commands)  # train.set applies to both


def test_an_undefined_name_says_how_to_define_it_in_one_line(tmp_path):
    """In-process through the plan (the line reaches the user through Snakemake as every plan
    error does: tests/test_workflow.py, test_a_bad_config_stops_snakemake_with_one_line...)."""
    from workflow.plan import Plan, PlanError

    cfg = {"results": str(tmp_path / "results"),
           "experiments": {"e": {"variants": ["td3", "td3-fast"], "tasks": ["Hopper-v5"],
                                 "seeds": [0], "budget": {"steps": 100, "eval_every": 50}}}}
    with pytest.raises(PlanError) as err:
        Plan(cfg)
    line = str(err.value)
    assert "\n" not in line
    assert line.startswith("experiment 'e': unknown variant 'td3-fast'; defined variants: td3. "
                           "A built-in algorithm (ddpg, td3,")
    assert "`td3-fast: {algo: td3, set: {policy_freq: 1}}`" in line
    assert not (tmp_path / "results").exists()
