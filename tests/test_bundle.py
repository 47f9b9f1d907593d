"""Bundles (analysis/bundle.py), outside curves (analysis/curves.py) and provenance
(analysis/provenance.py) on real tiny runs: export, the integrity checks, the choice of source
per run, and reading runs in place. The workflow stories (a fresh clone rebuilding tables from a
bundle, two halves merged, a conflict) are in tests/test_results_workflow.py."""
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pandas as pd
import pytest

from algorithms import registry
from analysis import bundle as B
from analysis.curves import CurvesError, load_curve_set, tidy_rows
from analysis.provenance import sources_of, summary_line
from analysis.tidy import load_runs

ROOT = Path(__file__).resolve().parents[1]
TAG = "steps120-eval60-start50"
SETTINGS = {"hidden": 16, "batch_size": 8, "eval_episodes": 1, "eval_every": 60,
            "start_steps": 50}


def train(out: Path, seeds=(0, 1), steps=120, algo="td3", **extra):
    sets = [f"{k}={v}" for k, v in {**SETTINGS, **extra}.items()]
    cmd = [sys.executable, "-m", "algorithms.train", "--algo", algo, "--task", "ToyEnv",
           "--seed", *map(str, seeds), "--steps", str(steps), "--set", *sets, "--out", str(out)]
    done = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """A results folder with td3 seeds 0 and 1 on ToyEnv (120 steps) and seed 0 at 240 steps."""
    root = tmp_path_factory.mktemp("results")
    train(root / "runs" / "ToyEnv" / "td3" / TAG)
    train(root / "runs" / "ToyEnv" / "td3" / "steps240-eval60-start50", seeds=(0,), steps=240)
    return root


def planned(results_dir, seed, steps=120, variant="td3"):
    hp = registry.resolve("td3", {**SETTINGS, "steps": steps})
    key = ("ToyEnv", variant, f"steps{steps}-eval60-start50", seed)
    return B.PlannedRun(key, str(results_dir / "runs" / "ToyEnv" / variant / key[2] / f"seed{seed}"),
                        "ToyEnv", variant, "td3", hp, seed)


def rewrite(src: Path, dst: Path, edit):
    """A copy of a zip archive with edit(name, data) -> data (None drops the member)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            data = edit(info.filename, zin.read(info.filename))
            if data is not None:
                zout.writestr(info, data)
    return dst


# ----------------------------------------------------------------------------------- export
def test_export_holds_the_run_files_and_a_checked_manifest(results, tmp_path):
    (results / "runs" / "ToyEnv" / "td3" / TAG / "checkpoint" / "seed0").mkdir(parents=True)
    (results / "runs" / "ToyEnv" / "td3" / TAG / "checkpoint" / "seed0" / "x.pt").write_bytes(b"ckpt")
    out = tmp_path / "b.zip"
    m = B.export_bundle(results, out, configs=[ROOT / "config" / "smoke.yaml"], tasks=["ToyEnv"])
    names = set(zipfile.ZipFile(out).namelist())
    run = f"runs/ToyEnv/td3/{TAG}/seed0"
    assert {f"{run}/{n}" for n in B.RUN_FILES} <= names  # value_profile.csv: a ToyEnv run
    assert "config/smoke.yaml" in names and B.MANIFEST in names
    assert not any("checkpoint" in n or n.endswith(".log") for n in names)
    assert m["schema"] == B.SCHEMA and m["licence"] == "MIT" and "EBP" in m["citation"]
    assert len(m["runs"]) == 3 and m["commits"] and m["versions"][0]["torch"].startswith("2.")
    data = zipfile.ZipFile(out).read(f"{run}/eval.csv")
    assert m["files"][f"{run}/eval.csv"] == B.sha256(data)
    assert m["id"] == B.manifest_id(m["files"])
    # the same files give the same archive, byte for byte
    again = tmp_path / "again.zip"
    m2 = B.export_bundle(results, again, configs=[ROOT / "config" / "smoke.yaml"], tasks=["ToyEnv"])
    assert m2["id"] == m["id"]
    assert B.open_bundle(out).id == m["id"]


def test_export_filters_and_refuses_an_empty_selection(results, tmp_path):
    m = B.export_bundle(results, tmp_path / "s1.zip", seeds=[1])
    assert [r["seed"] for r in m["runs"]] == [1]
    with pytest.raises(B.BundleError, match="nothing to export"):
        B.export_bundle(results, tmp_path / "none.zip", variants=["sac"])
    assert not (tmp_path / "none.zip").exists()


# -------------------------------------------------------------------------------- integrity
@pytest.fixture()
def good(results, tmp_path):
    out = tmp_path / "good.zip"
    B.export_bundle(results, out)
    return out


def _eval_member(name):
    return name.endswith("seed0/eval.csv") and TAG in name


@pytest.mark.parametrize("fault, edit, message", [
    ("tampered", lambda n, d: d.replace(b",", b";", 1) if _eval_member(n) else d,
     "checksum mismatch for runs/ToyEnv/td3/steps120-eval60-start50/seed0/eval.csv"),
    ("missing file", lambda n, d: None if _eval_member(n) else d, "listed in the manifest but missing"),
    ("wrong version", lambda n, d: d.replace(b'"schema": 1', b'"schema": 99') if n == B.MANIFEST else d,
     "unknown bundle schema version 99"),
    ("no manifest", lambda n, d: None if n == B.MANIFEST else d, "no manifest.json"),
])
def test_a_damaged_bundle_is_refused_with_one_line(good, tmp_path, fault, edit, message):
    bad = rewrite(good, tmp_path / "bad.zip", edit)
    with pytest.raises(B.BundleError, match=message.replace("(", r"\(")) as err:
        B.open_bundle(bad)
    assert "\n" not in str(err.value) and str(bad) in str(err.value)


def test_an_extra_file_and_a_truncated_archive_are_refused(good, tmp_path):
    extra = tmp_path / "extra.zip"
    shutil.copyfile(good, extra)
    with zipfile.ZipFile(extra, "a") as z:
        z.writestr("runs/notes.txt", "hello")
    with pytest.raises(B.BundleError, match="runs/notes.txt is not in the manifest"):
        B.open_bundle(extra)
    cut = tmp_path / "cut.zip"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(B.BundleError, match="not a readable zip archive"):
        B.open_bundle(cut)
    with pytest.raises(B.BundleError, match="file not found"):
        B.open_bundle(tmp_path / "absent.zip")


# ------------------------------------------------------------------------- choosing sources
def test_a_held_run_comes_from_the_bundle_and_reads_in_place(good, tmp_path):
    bundle = B.open_bundle(good)
    fresh = tmp_path / "fresh"
    chosen = B.choose_sources([planned(fresh, 0), planned(fresh, 1), planned(fresh, 2)], [bundle])
    assert set(chosen) == {planned(fresh, 0).key, planned(fresh, 1).key}  # seed 2: to train
    src = chosen[planned(fresh, 0).key]
    assert src.kind == "bundle" and src.label == f"bundle:{bundle.id[:12]}"
    record = {"experiment": "e", "suite": "toy", "task": "ToyEnv", "variant": "td3",
              "algo": "td3", "seed": 0, "run_dir": src.run.location, "source": src.label}
    tidy = load_runs([record])
    assert list(tidy["step"]) == [0, 60, 120] and set(tidy["status"]) == {"finished"}
    assert set(tidy["source"]) == {src.label} and not fresh.exists()
    info = sources_of(tidy)
    assert info["bundles"][0]["runs"] == 1 and info["local_runs"] == 0
    assert summary_line(info).startswith(f"bundle {bundle.id[:12]} (1 runs)")


def test_identical_sources_are_used_once_and_different_ones_need_a_winner(results, good, tmp_path):
    same = B.open_bundle(shutil.copyfile(good, tmp_path / "copy.zip"))
    first = B.open_bundle(good)
    chosen = B.choose_sources([planned(tmp_path, 0)], [first, same])
    assert chosen[planned(tmp_path, 0).key].run.bundle is first
    # the local folder holds the same finished run: identical content, local first
    chosen = B.choose_sources([planned(results, 0)], [first])
    assert chosen[planned(results, 0).key].kind == "local"
    # another result for the same run: a conflict, resolved by import_prefer
    other_root = tmp_path / "other"
    shutil.copytree(results / "runs", other_root / "runs")
    ev = other_root / "runs" / "ToyEnv" / "td3" / TAG / "seed0" / "eval.csv"
    ev.write_text(ev.read_text().replace("\n60,", "\n60,1", 1))
    B.export_bundle(other_root, tmp_path / "other.zip", seeds=[0])
    other = B.open_bundle(tmp_path / "other.zip")
    with pytest.raises(B.BundleError) as err:
        B.choose_sources([planned(tmp_path, 0)], [first, other])
    text = str(err.value)
    assert "ToyEnv/td3 seed 0 differs between" in text and first.name in text \
        and other.name in text and "import_prefer" in text
    chosen = B.choose_sources([planned(tmp_path, 0)], [first, other], prefer=[str(tmp_path / "other.zip")])
    assert chosen[planned(tmp_path, 0).key].run.bundle is other
    chosen = B.choose_sources([planned(results, 0)], [other], prefer=["local"])
    assert chosen[planned(results, 0).key].kind == "local"


def test_a_longer_run_stands_in_only_when_the_config_says_so(good, tmp_path):
    bundle = B.open_bundle(good)
    want = planned(tmp_path, 0, steps=60)
    assert B.choose_sources([want], [bundle]) == {}
    chosen = B.choose_sources([want], [bundle], longer_budgets=True)
    src = chosen[want.key]
    assert src.max_step == 60 and int(src.run.hyperparams["steps"]) == 120
    record = {"experiment": "e", "suite": "toy", "task": "ToyEnv", "variant": "td3",
              "algo": "td3", "seed": 0, "run_dir": src.run.location, "max_step": 60}
    tidy = load_runs([record])
    assert list(tidy["step"]) == [0, 60] and set(tidy["budget"]) == {60}
    assert set(tidy["status"]) == {"finished"}


def test_a_bundle_run_contradicting_the_configs_variant_is_refused(good):
    bundle = B.open_bundle(good)
    hp = registry.resolve("td3", {**SETTINGS, "hidden": 32})
    with pytest.raises(B.BundleError, match=r"contradicts this config's variant 'td3': 'hidden' "
                                            r"is 16.0 there, 32.0 here"):
        B.check_variants([bundle], {"td3": ("td3", hp)})
    with pytest.raises(B.BundleError, match="is algorithm td3, but this config's variant 'td3' is ddpg"):
        B.check_variants([bundle], {"td3": ("ddpg", registry.resolve("ddpg", {}))})
    # the budget may differ (it is part of the run, not of the variant)
    B.check_variants([bundle], {"td3": ("td3", registry.resolve("td3", {**SETTINGS,
                                                                         "steps": 999}))})


def test_identity_ignores_checkpointing_and_the_seed_group_but_not_the_budget():
    hp = registry.resolve("td3", {})
    base = B.run_identity("ToyEnv", "td3", hp, 0)
    assert B.run_identity("ToyEnv", "td3", {**hp, "checkpoint_every": 7}, 0) == base
    assert B.run_identity("ToyEnv", "td3", {**hp, "steps": 7}, 0) != base
    assert B.run_identity("ToyEnv", "td3", {**hp, "tau": 0.005 * 2}, 0) != base
    # a key the run's code did not have yet counts as its registry default
    older = {k: v for k, v in hp.items() if k != "update_start"}
    assert B.run_identity("ToyEnv", "td3", older, 0) == base
    # 1 and 1.0 are the same number
    assert B.run_identity("ToyEnv", "td3", {**hp, "gamma": 1}, 0) == \
        B.run_identity("ToyEnv", "td3", {**hp, "gamma": 1.0}, 0)


def test_a_run_older_than_a_changed_default_keeps_the_value_it_ran_with(monkeypatch):
    """A key a recorded run lacks is its default then: today's default, unless the class names
    a FORMER_DEFAULTS value (the default changed after the key was added)."""
    from algorithms.td3 import TD3

    hp = registry.resolve("td3", {})
    older = {k: v for k, v in hp.items() if k != "update_start"}
    assert B.recorded_hyperparams("td3", older) == older
    monkeypatch.setattr(TD3, "FORMER_DEFAULTS", {"update_start": "start_steps_old"},
                        raising=False)
    as_ran = B.recorded_hyperparams("td3", older)
    assert as_ran["update_start"] == "start_steps_old"
    assert B.run_identity("ToyEnv", "td3", as_ran, 0) != B.run_identity("ToyEnv", "td3", hp, 0)
    # a run that records the key keeps its own value
    assert B.recorded_hyperparams("td3", hp)["update_start"] == hp["update_start"]
    assert B.hyperparam_difference("td3", as_ran, {}) == (
        f"'update_start' is start_steps_old there, {hp['update_start']} here")


# ----------------------------------------------------------------------------- outside curves
TASKS = {"HalfCheetah-v5": "gym", "ToyEnv": "toy"}
GOOD_CSV = ("suite,task,algorithm,seed,step,return\n"
            "gym,HalfCheetah-v5,sac,0,0,-1.5\ngym,HalfCheetah-v5,sac,0,5000,100\n"
            "gym,HalfCheetah-v5,sac,1,0,-2\ngym,HalfCheetah-v5,sac,1,5000,90.5\n")
META = "name: zoo\nsource: someone's suite\nprotocol: 10 episodes every 5000 steps\ncitation: X et al.\n"


def curve_files(tmp_path, csv=GOOD_CSV, meta=META):
    (tmp_path / "zoo.csv").write_text(csv)
    (tmp_path / "zoo.yaml").write_text(meta)
    return tmp_path / "zoo.yaml"


def test_outside_curves_become_tidy_rows_labelled_with_their_source(tmp_path):
    c = load_curve_set(curve_files(tmp_path), TASKS)
    rows = tidy_rows(c, "gym", ["HalfCheetah-v5"])
    assert set(rows["variant"]) == {"sac@zoo"} and set(rows["source"]) == {"curves:zoo"}
    assert list(rows["seed"]) == [0, 0, 1, 1] and set(rows["budget"]) == {5000}
    assert rows["return"].tolist() == [-1.5, 100.0, -2.0, 90.5]
    assert c.label("sac") == "SAC (zoo)"
    assert tidy_rows(c, "toy", ["ToyEnv"]).empty


@pytest.mark.parametrize("csv, meta, message", [
    (GOOD_CSV.replace("return\n", "score\n", 1), META, "lacks column\\(s\\) return"),
    (GOOD_CSV.replace(",100\n", ",abc\n"), META, "line 3: return = 'abc' is not a finite number"),
    (GOOD_CSV.replace(",5000,100", ",50.5,100"), META, "line 3: step = '50.5' is not a whole number"),
    (GOOD_CSV + "gym,HalfCheetah-v5,sac,0,5000,3\n", META, "duplicate rows for task HalfCheetah-v5, "
     "algorithm sac, seed 0, step 5000"),
    (GOOD_CSV.replace("gym,HalfCheetah-v5,sac,1,0", "gym,Hopper-v9,sac,1,0"), META,
     "line 4: unknown task 'Hopper-v9'"),
    (GOOD_CSV.replace("gym,HalfCheetah-v5,sac,1,0", "dmc,HalfCheetah-v5,sac,1,0"), META,
     "task HalfCheetah-v5 is in suite gym, not 'dmc'"),
    (GOOD_CSV, META.replace("citation: X et al.\n", ""), "'citation' is missing"),
    (GOOD_CSV, META + "colour: red\n", "unknown key 'colour'"),
])
def test_bad_outside_curves_are_refused_with_one_line(tmp_path, csv, meta, message):
    with pytest.raises(CurvesError, match=message) as err:
        load_curve_set(curve_files(tmp_path, csv, meta), TASKS)
    assert "\n" not in str(err.value)


def test_cli_exports_verifies_and_names_a_fault(results, tmp_path):
    run = [sys.executable, "-m", "analysis.bundle"]
    out = tmp_path / "cli.zip"
    done = subprocess.run(run + ["export", str(results), str(out), "--tasks", "ToyEnv"], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0 and "3 runs" in done.stdout, done.stderr
    done = subprocess.run(run + ["verify", str(out)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0 and ": OK, 3 runs" in done.stdout
    before = out.read_bytes()
    done = subprocess.run(run + ["export", str(results), str(out), "--seeds", "0"], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 1 and "exists; pass --overwrite" in done.stderr
    assert out.read_bytes() == before
    bad = rewrite(out, tmp_path / "bad.zip",
                  lambda n, d: d + b"x" if n.endswith("run.json") else d)
    done = subprocess.run(run + ["verify", str(bad)], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 1 and done.stderr.count("\n") == 1 and "checksum mismatch" in done.stderr
    manifest = json.loads(zipfile.ZipFile(out).read(B.MANIFEST))
    assert pd.Series([r["status"] for r in manifest["runs"]]).eq("finished").all()


def test_an_unfinished_bundle_run_is_labelled_never_used_as_finished(results, tmp_path):
    partial = tmp_path / "partial"
    shutil.copytree(results / "runs" / "ToyEnv" / "td3" / TAG / "seed1",
                    partial / "runs" / "ToyEnv" / "td3" / TAG / "seed1")
    run_json = partial / "runs" / "ToyEnv" / "td3" / TAG / "seed1" / "run.json"
    run = json.loads(run_json.read_text())
    run.update(status="running", steps_done=60)
    run_json.write_text(json.dumps(run))
    B.export_bundle(partial, tmp_path / "partial.zip")
    bundle = B.open_bundle(tmp_path / "partial.zip")
    src = B.choose_sources([planned(tmp_path / "none", 1)], [bundle])[planned(tmp_path / "none", 1).key]
    record = {"experiment": "e", "suite": "toy", "task": "ToyEnv", "variant": "td3",
              "algo": "td3", "seed": 1, "run_dir": src.run.location, "source": src.label}
    assert set(load_runs([record])["status"]) == {"running"}


def test_the_suite_is_licensed_and_citable():
    import yaml
    assert "MIT License" in (ROOT / "LICENSE").read_text()
    cff = yaml.safe_load((ROOT / "CITATION.cff").read_text())
    assert cff["license"] == "MIT" and cff["cff-version"] == "1.2.0"
    assert cff["references"][0]["title"] == "Expert Behavior Prior Reinforcement Learning"


def test_a_snapshot_copies_the_runs_and_tabulates_each_budget(results, tmp_path):
    from analysis.snapshot import snapshot

    records = snapshot(results, tmp_path / "snap")
    assert len(records) == 3
    copied = tmp_path / "snap" / "runs" / "ToyEnv" / "td3" / TAG / "seed1"
    for name in B.RUN_FILES:
        assert (copied / name).read_bytes() == (results / "runs" / "ToyEnv" / "td3" / TAG /
                                                "seed1" / name).read_bytes()
    table = pd.read_csv(tmp_path / "snap" / f"{TAG}_results.csv")
    assert table["n_seeds"].tolist() == [2] and table["step"].tolist() == [120]
    assert (tmp_path / "snap" / "steps240-eval60-start50_learning_curves.png").is_file()
    per_seed = pd.read_csv(tmp_path / "snap" / f"{TAG}_per_seed.csv")
    assert per_seed["seed"].tolist() == [0, 1] and set(per_seed["last_step"]) == {120}
    for row in per_seed.itertuples():
        curve = pd.read_csv(results / "runs" / "ToyEnv" / "td3" / TAG / f"seed{row.seed}" /
                            "eval.csv")
        assert row.last_return == pytest.approx(curve["return_mean"].iloc[-1])
        assert row.best_return == pytest.approx(curve["return_mean"].max())


def test_the_per_seed_table_by_hand(tmp_path):
    from analysis.tables import per_seed_table

    tidy = pd.DataFrame({"task": ["T"] * 8, "variant": ["a"] * 4 + ["b"] * 4,
                         "seed": [0] * 8, "status": ["finished"] * 8,
                         "step": [0, 10, 20, 30] * 2,
                         "return": [-100, -50, -10, -12, 0, 990, 1000, 1000]})
    table = per_seed_table(tidy, tmp_path / "t")
    a, b = table.iloc[0], table.iloc[1]
    # a: best -10 at 20; the bar is -100 + 0.99 * 90 = -10.9, first reached at 20; last -12
    assert (a.best_return, a.best_step, a.first_near_best_step, a.last_return) == (-10, 20, 20, -12)
    # b: best 1000 first at 20 (the earliest of the tie); the bar 990 is first reached at 10
    assert (b.best_return, b.best_step, b.first_near_best_step) == (1000, 20, 10)
    assert "| T | b | 0 | finished | 30 | 1000 | 1000 | 20 | 10 |" in (tmp_path / "t.md").read_text()


@pytest.mark.parametrize("module", ["analysis.snapshot", "analysis.mechanism"])
def test_a_snapshot_of_a_folder_without_runs_stops_in_one_line(module, tmp_path):
    result = subprocess.run([sys.executable, "-m", module, str(tmp_path / "none"),
                             str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode != 0
    assert result.stderr.strip() == f"error: {tmp_path / 'none'} has no runs/ folder"
    assert not (tmp_path / "out").exists()
    usage = subprocess.run([sys.executable, "-m", module], capture_output=True, text=True, cwd=ROOT)
    assert usage.returncode != 0 and usage.stderr.startswith(f"usage: python -m {module} RESULTS OUT")
