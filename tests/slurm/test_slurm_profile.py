"""The SLURM profile (workflow/profiles/slurm) and the single-node cluster scripts.

The fast tests need no cluster: the profile parses, the installed Snakemake and SLURM plugin
accept every key of it (a dry run), and it gives the resources docs/slurm.md promises. The end
to end run through a real cluster (root, installs slurm-wlm) is opt-in: RUN_SLURM_TESTS=1;
CI runs it as scripts/ci_slurm_smoke.sh from .ci/run.
"""
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from tests.test_workflow import snakemake_env  # a dry run asks no controller

ROOT = Path(__file__).resolve().parents[2]
PROFILE = ROOT / "workflow" / "profiles" / "slurm"
SNAKEFILE = ROOT / "tests" / "slurm" / "Snakefile"
SNAKEMAKE = [sys.executable, "-m", "snakemake"]


def test_profile_keys():
    cfg = yaml.safe_load((PROFILE / "config.yaml").read_text())
    assert cfg["executor"] == "slurm"
    assert cfg["slurm-status-command"] == "squeue"  # no accounting database: sacct is useless
    assert cfg["default-resources"]["slurm_partition"] == "main"
    assert cfg["default-resources"]["cpus_per_task"] == "threads"
    # the train job's memory, runtime and GPUs come from the workflow config, not the profile
    assert set(cfg["set-resources"]["train"]) == {"cpus_per_task"}


def _resources(out, rule):
    """The `resources:` line of the dry run's first job of `rule`, as a dict."""
    m = re.search(rf"rule {rule}:\n(?:    .*\n)*?    resources: (.*)\n", out)
    assert m, out
    return dict(kv.split("=", 1) for kv in m.group(1).split(", "))


def test_dry_run_through_profile(tmp_path):
    proc = subprocess.run(
        SNAKEMAKE + ["-n", "-s", str(SNAKEFILE), "--workflow-profile", str(PROFILE),
                     "--directory", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env=snakemake_env())
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    train = _resources(out, "train")
    assert train["slurm_partition"] == "main"
    assert train["cpus_per_task"] == "1"  # threads: 1
    assert train["mem_mb"] == "500" and train["runtime"] == "5"  # the rule's own resources win
    table = _resources(out, "table_summary")
    assert table["mem_mb"] == "2000" and table["runtime"] == "30"  # the profile's defaults


@pytest.mark.parametrize("script", ["slurm_cluster.sh", "ci_slurm_smoke.sh"])
def test_scripts_parse(script):
    subprocess.run(["bash", "-n", str(ROOT / "scripts" / script)], check=True)


@pytest.mark.skipif(os.environ.get("RUN_SLURM_TESTS") != "1" or os.geteuid() != 0,
                    reason="starts a real SLURM cluster: set RUN_SLURM_TESTS=1 (as root)")
def test_end_to_end_through_slurm(tmp_path):
    proc = subprocess.run(
        ["bash", str(ROOT / "scripts" / "ci_slurm_smoke.sh"), "-s", str(SNAKEFILE),
         "--directory", str(tmp_path)],
        cwd=ROOT, capture_output=True, text=True, timeout=600)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out
    assert "2 train jobs ran as SLURM jobs" in out, out
    assert re.search(r"ci_slurm_smoke: snakemake exit 0, 3 sbatch jobs", out), out
