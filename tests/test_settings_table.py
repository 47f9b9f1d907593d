"""The settings that ran (analysis.settings_table): per variant, the values its runs' run.json
recorded (not the registry's defaults), the config's resolved values for runs not made yet, the
runs that differ named, a plug-in's own docs kept; and through the workflow on a tiny real run,
where hidden 64 and start_steps 1000 show as 64 and 1000 and the paper's table is unchanged."""
import json
import os
import shutil
from pathlib import Path

import pandas as pd
import yaml

from algorithms import registry
from analysis.settings_table import settings_table
from tests.test_workflow import ROOT, job_counts, snakemake


def write_run(folder: Path, algo: str, **hp) -> Path:
    """A hand-made run folder: run.json with the registry's settings of `algo` and `hp`."""
    folder.mkdir(parents=True, exist_ok=True)
    record = {"algo": algo, "status": "finished", "hyperparams": registry.resolve(algo, hp)}
    (folder / "run.json").write_text(json.dumps(record))
    return folder / "run.json"


def run(run_json, experiment="e", planned=None, task="ToyEnv", seed=0):
    return {"run_json": str(run_json), "planned": planned or {}, "experiment": experiment,
            "task": task, "seed": seed}


def rows_of(frame, variant):
    return frame[frame["variant"] == variant].set_index("hyperparameter")


def test_recorded_values_not_defaults(tmp_path):
    small = {"hidden": 64, "start_steps": 1000, "steps": 3000}
    runs = [run(write_run(tmp_path / f"seed{s}", "td3", **small), seed=s) for s in (0, 1)]
    frame = settings_table({"td3": {"algo": "td3", "label": "TD3", "runs": runs}},
                           tmp_path / "settings")
    td3 = rows_of(frame, "td3")
    assert td3.loc["hidden", "value"] == "64" and td3.loc["hidden", "default"] == "256"
    assert td3.loc["start_steps", "value"] == "1000"
    assert td3.loc["steps", "value"] == "3000"
    assert td3.loc["tau", "value"] == "5e-3" and not td3["differs"].any()
    assert set(td3["runs_recorded"]) == {2} and set(td3["runs_planned"]) == {0}
    # the checkpoint cadence never changes a result: not a row
    assert "checkpoint_every" not in td3.index and "checkpoint_minutes" not in td3.index
    md = (tmp_path / "settings.md").read_text()
    assert "Variant td3 (TD3), algorithm td3: 2 runs, settings as their run.json recorded" in md
    assert "| hidden | 64 | 256 |" in md
    csv = pd.read_csv(tmp_path / "settings.csv", keep_default_na=False)
    assert list(csv["value"][csv["hyperparameter"] == "hidden"]) == ["64"]


def test_runs_not_made_yet_show_the_config_and_differences_are_named(tmp_path):
    planned = registry.resolve("td3", {"hidden": 64, "steps": 4000})
    runs = [run(write_run(tmp_path / "a" / "seed0", "td3", hidden=64, steps=2000), "a"),
            run(write_run(tmp_path / "a" / "seed1", "td3", hidden=64, steps=2000), "a", seed=1),
            run(tmp_path / "b" / "seed0" / "run.json", "b", planned)]  # not made yet
    frame = settings_table({"td3": {"algo": "td3", "label": None, "runs": runs}},
                           tmp_path / "settings")
    td3 = rows_of(frame, "td3")
    assert td3.loc["hidden", "value"] == "64" and not td3.loc["hidden", "differs"]
    assert td3.loc["steps", "value"] == "2000 (2 runs) / 4000 (1 run)"
    assert td3.loc["steps", "differs"] and td3["differs"].sum() == 1
    md = (tmp_path / "settings.md").read_text()
    assert "2 runs as recorded in run.json, 1 not made yet as the config resolves them" in md
    assert "td3: its runs differ on steps: 2000 in experiment(s) a; 4000 in experiment(s) b" in md


def test_one_run_json_of_two_experiments_counts_once(tmp_path):
    path = write_run(tmp_path / "seed0", "td3", hidden=32)
    frame = settings_table({"td3": {"algo": "td3", "label": None,
                                    "runs": [run(path, "a"), run(path, "b")]}},
                           tmp_path / "settings")
    assert set(frame["runs_recorded"]) == {1}


def test_a_plugin_keeps_its_own_docs(tmp_path, monkeypatch):
    source = (ROOT / "examples" / "td3_layernorm.py").read_text()
    mine = source.replace('"target update rate"', '"MY OWN tau doc"')
    assert mine != source
    (tmp_path / "my_plug.py").write_text(mine)
    monkeypatch.syspath_prepend(str(tmp_path))
    algo = "my_plug:TD3LayerNorm"
    runs = [run(write_run(tmp_path / "p" / "seed0", algo, hidden=16))]
    td3 = [run(write_run(tmp_path / "t" / "seed0", "td3", hidden=16))]
    frame = settings_table({"ln": {"algo": algo, "label": "TD3-LN", "runs": runs},
                            "td3": {"algo": "td3", "label": "TD3", "runs": td3}},
                           tmp_path / "settings")
    assert rows_of(frame, "ln").loc["tau", "description"] == "MY OWN tau doc"
    assert rows_of(frame, "td3").loc["tau", "description"] == \
        registry.agent_class("td3").HYPERPARAMS["tau"][1]
    assert "critic_lr" not in rows_of(frame, "ln").index  # its own keys, not TD3's
    assert rows_of(frame, "ln").loc["lr", "value"] == "3e-4"
    assert list(dict.fromkeys(frame["variant"])) == ["ln", "td3"]  # the given order


def test_old_and_unreadable_run_jsons_say_so(tmp_path):
    old = write_run(tmp_path / "old" / "seed0", "td3", hidden=64)
    record = json.loads(old.read_text())
    del record["hyperparams"]["reward_noise"]  # a run older than the key
    old.write_text(json.dumps(record))
    broken = tmp_path / "broken" / "seed0" / "run.json"
    broken.parent.mkdir(parents=True)
    broken.write_text("{not json")
    planned = registry.resolve("td3", {"hidden": 64})
    frame = settings_table({"td3": {"algo": "td3", "label": None,
                                    "runs": [run(old), run(broken, planned=planned)]}},
                           tmp_path / "settings")
    td3 = rows_of(frame, "td3")
    assert td3.loc["hidden", "value"] == "64"
    assert td3.loc["reward_noise", "value"] == "0.0 (the default: 1 run older than the key)"
    assert "1 run with a run.json that cannot be read" in (tmp_path / "settings.md").read_text()


def test_a_tiny_workflow_run_shows_what_ran(tmp_path):
    """hidden 64, batch 8 and start_steps 1000 (train.set and the budget) for TD3 and the
    example plug-in with its own `set:`: the settings table shows them, only these two
    algorithms, the plug-in's own docs, and follows a changed run.json; the paper's table stays
    the registry's."""
    cfg = {"plugins": ["examples"],
           "variants": {"ln": {"algo": "td3_layernorm:TD3LayerNorm", "set": {"tau": 0.01}}},
           "train": {"set": {"hidden": 64, "batch_size": 8, "eval_episodes": 1}},
           "experiments": {"e": {"variants": ["td3", "ln"], "tasks": ["ToyEnv"], "seeds": [0],
                                 "budget": {"steps": 1100, "eval_every": 550,
                                            "start_steps": 1000}}}}
    config = tmp_path / "config.yaml"
    config.write_text(yaml.safe_dump(cfg))
    workdir = tmp_path / "wd"
    targets = ["results/tables/settings.md", "results/tables/hyperparameters.md"]  # no other job
    done = snakemake(*targets, "--cores", "1", f"--configfile={config}", workdir=workdir)
    assert done.returncode == 0, (done.stdout + done.stderr)[-3000:]
    tables = workdir / "results" / "tables"
    md = (tables / "settings.md").read_text()
    assert md.startswith("Variant td3 (TD3), algorithm td3: 1 run, settings as its run.json")
    for row in ("| hidden | 64 | 256 |", "| start_steps | 1000 | 25000 |",
                "| batch_size | 8 | 256 |", "| steps | 1100 | 2000000 |",
                "| eval_every | 550 | 5000 |", "| eval_episodes | 1 | 10 |"):
        assert row in md, row
    td3_block, ln_block = md.split("\nVariant ln")
    assert md.count("Variant ") == 2  # only the algorithms the config uses
    assert "| tau | 5e-3 | 5e-3 | target update rate: theta' <- " in td3_block
    assert " (TD3-LN), algorithm td3_layernorm:TD3LayerNorm: 1 run, " in ln_block
    assert "| tau | 0.01 | 5e-3 | target update rate |" in ln_block  # its own doc
    assert "| hidden | 64 | 256 |" in ln_block and "critic_lr" not in ln_block
    csv = pd.read_csv(tables / "settings.csv", keep_default_na=False)
    assert list(dict.fromkeys(csv["variant"])) == ["td3", "ln"]
    assert set(csv["algo"]) == {"td3", "td3_layernorm:TD3LayerNorm"}
    paper = (tables / "hyperparameters.md").read_text()  # the registry's, all eight
    hidden = next(line for line in paper.splitlines() if line.startswith("| hidden |"))
    assert "256" in hidden and " 64 " not in hidden and "EBP" in paper
    # a run.json rewritten (a run resumed, extended) makes the table stale (Snakemake compares
    # the checksum of a newer small input: the content must change, a touch is not enough)
    run_json = next((workdir / "results" / "runs").glob("**/run.json"))
    record = json.loads(run_json.read_text())
    record["wall_s"] += 1.0
    run_json.write_text(json.dumps(record))
    later = run_json.stat().st_mtime + 10
    os.utime(run_json, (later, later))
    dry = snakemake(*targets, "-n", "--quiet", "rules", f"--configfile={config}",
                    workdir=workdir)
    assert dry.returncode == 0, dry.stderr[-2000:]
    counts = job_counts(dry.stdout)
    assert counts.get("table_settings") == 1 and "train" not in counts, dry.stdout


def test_in_the_report_each_variant_is_a_table_of_its_own(tmp_path):
    from analysis.report import markdown_to_html

    runs = [run(write_run(tmp_path / "seed0", "td3", hidden=64))]
    settings_table({"a": {"algo": "td3", "label": None, "runs": runs},
                    "b": {"algo": "td3", "label": None, "runs": runs}}, tmp_path / "settings")
    page = markdown_to_html((tmp_path / "settings.md").read_text(), "settings")
    assert page.count("<table ") == 2
    assert 'id="settings"' in page and 'id="settings-2"' in page
    assert '<p class="note">Variant b, algorithm td3: 1 run, settings as its run.json' in page
    assert "<td>hidden</td><td>64</td><td>256</td>" in page
