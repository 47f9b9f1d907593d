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
from analysis.tidy import load_diagnostics, load_runs
from tests import warm_fork

ROOT = Path(__file__).resolve().parents[1]
TAG = "steps120-eval60-start50"
SETTINGS = {"hidden": 16, "batch_size": 8, "eval_episodes": 1, "eval_every": 60,
            "start_steps": 50}


def train(out: Path, seeds=(0, 1), steps=120, algo="td3", **extra):
    sets = [f"{k}={v}" for k, v in {**SETTINGS, **extra}.items()]
    cmd = [sys.executable, "-m", "algorithms.train", "--algo", algo, "--task", "ToyEnv",
           "--seed", *map(str, seeds), "--steps", str(steps), "--set", *sets, "--out", str(out)]
    done = warm_fork.run(cmd, cwd=ROOT, timeout=300)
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
    assert src.kind == "bundle" and src.label == f"bundle:{bundle.id}"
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
                                            r"is 16 there, 32 here"):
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


@pytest.mark.parametrize("module", ["analysis.snapshot", "studies.ebp_mechanism.snapshot"])
def test_a_snapshot_of_a_folder_without_runs_stops_in_one_line(module, tmp_path):
    result = subprocess.run([sys.executable, "-m", module, str(tmp_path / "none"),
                             str(tmp_path / "out")], capture_output=True, text=True, cwd=ROOT)
    assert result.returncode != 0
    assert result.stderr.strip() == f"error: {tmp_path / 'none'} has no runs/ folder"
    assert not (tmp_path / "out").exists()
    usage = subprocess.run([sys.executable, "-m", module], capture_output=True, text=True, cwd=ROOT)
    assert usage.returncode != 0 and usage.stderr.startswith(f"usage: python -m {module} RESULTS OUT")


# ------------------------------------------- files from others are data: limits, malformed input
def forge(src: Path, dst: Path, edit=lambda n, d: d, manifest_edit=lambda m: m, extra=()):
    """A self-consistent copy of a bundle (checksums and id recomputed, as someone editing it on
    purpose would): edit(name, data) -> data for every member but the manifest, `extra` members
    (name, data) added, then manifest_edit(manifest) -> manifest."""
    with zipfile.ZipFile(src) as z:
        manifest = json.loads(z.read(B.MANIFEST))
        files = {n: edit(n, z.read(n)) for n in z.namelist() if n != B.MANIFEST}
    files.update(extra)
    manifest["files"] = {n: B.sha256(d) for n, d in sorted(files.items())}
    manifest["id"] = B.manifest_id(manifest["files"])
    manifest = manifest_edit(manifest)
    with zipfile.ZipFile(dst, "w", zipfile.ZIP_DEFLATED) as z:
        for n, d in sorted(files.items()):
            z.writestr(n, d)
        z.writestr(B.MANIFEST, manifest if isinstance(manifest, str) else json.dumps(manifest))
    return dst


RUN = f"runs/ToyEnv/td3/{TAG}/seed0"


def run_json_edit(change):
    """An edit of seed 0's run.json: change(dict) -> the new JSON value, or bytes as they are."""
    def edit(name, data):
        if name != f"{RUN}/run.json":
            return data
        new = change(json.loads(data))
        return new if isinstance(new, bytes) else json.dumps(new).encode()
    return edit


def refused(path, message, **kw):
    with pytest.raises(B.BundleError) as err:
        B.open_bundle(path, **kw)
    text = str(err.value)
    assert "\n" not in text and text.startswith(f"bundle {Path(path).resolve()}"), text
    assert message in text, text
    return text


def verify_cli(path, *args):
    return subprocess.run([sys.executable, "-m", "analysis.bundle", "verify", str(path), *args],
                          cwd=ROOT, capture_output=True, text=True)


def patch_headers(path: Path, member: str, local_at: int, central_at: int, value: int):
    """Write a 2-byte field of a member's local header (at offset local_at) and its central
    directory entry (central_at), as a hand-made archive could hold it."""
    data = bytearray(path.read_bytes())
    info = zipfile.ZipFile(path).getinfo(member)
    data[info.header_offset + local_at: info.header_offset + local_at + 2] = \
        value.to_bytes(2, "little")
    at = data.find(b"PK\x01\x02")
    while at >= 0:
        size = int.from_bytes(data[at + 28: at + 30], "little")
        if data[at + 46: at + 46 + size].decode() == member:
            data[at + central_at: at + central_at + 2] = value.to_bytes(2, "little")
        at = data.find(b"PK\x01\x02", at + 46)
    path.write_bytes(bytes(data))


MALFORMED = {
    "run.json not JSON": (dict(edit=run_json_edit(lambda r: b"{not json")),
                          f"{RUN}/run.json: not valid JSON"),
    "seed a string": (dict(edit=run_json_edit(lambda r: {**r, "seed": "abc"})),
                      f"{RUN}/run.json: 'seed' is 'abc', expected a whole number"),
    "hyperparams a string": (dict(edit=run_json_edit(lambda r: {**r, "hyperparams": "x"})),
                             f"{RUN}/run.json: 'hyperparams' is 'x', expected an object"),
    "run.json a list": (dict(edit=run_json_edit(lambda r: [r])),
                        f"{RUN}/run.json: top level is list, expected an object"),
    "a budget key not a number": (
        dict(edit=run_json_edit(lambda r: {**r, "hyperparams": {**r["hyperparams"],
                                                                "steps": "many"}})),
        "hyperparams 'steps' is 'many', expected a whole number"),
    "seed not its folder's": (dict(edit=run_json_edit(lambda r: {**r, "seed": 7})),
                              "'seed' is 7, but its folder is seed0"),
    "runs [1]": (dict(manifest_edit=lambda m: {**m, "runs": [1]}),
                 "manifest.json 'runs' entry 0 is 1, expected an object with a 'dir'"),
    "runs a string": (dict(manifest_edit=lambda m: {**m, "runs": "abc"}),
                      "manifest.json 'runs' is a str, expected a list"),
    "files a list": (dict(manifest_edit=lambda m: {**m, "files": sorted(m["files"])}),
                     "manifest.json 'files' is a list, expected an object"),
    "manifest a list": (dict(manifest_edit=lambda m: [m]), "manifest.json has no schema version"),
    "manifest not JSON": (dict(manifest_edit=lambda m: "{"), "manifest.json is not valid JSON"),
    "a short id": (dict(manifest_edit=lambda m: {**m, "id": m["id"][:12]}),
                   "manifest.json 'id' is"),
    "a run folder outside runs/": (
        dict(manifest_edit=lambda m: {**m, "runs": [{**m["runs"][0], "dir": "../x/seed0"}]}),
        "run folder '../x/seed0' is not runs/<task>"),
}


@pytest.mark.parametrize("case", list(MALFORMED))
def test_every_malformed_bundle_is_one_line_from_the_reader_and_from_verify(good, tmp_path, case):
    forged, message = MALFORMED[case]
    bad = forge(good, tmp_path / "bad.zip", **forged)
    refused(bad, message)
    done = verify_cli(bad)
    assert done.returncode == 1 and done.stdout == "", done.stderr
    assert done.stderr.count("\n") == 1 and message in done.stderr, done.stderr
    assert "Traceback" not in done.stderr


def test_an_encrypted_member_and_an_unknown_compression_method_are_refused(good, tmp_path):
    member = f"{RUN}/eval.csv"
    encrypted = shutil.copyfile(good, tmp_path / "enc.zip")
    patch_headers(encrypted, member, 6, 8, 0x1)  # flag bit 0: encrypted
    refused(encrypted, f"member {member} is encrypted")
    method = tmp_path / "method.zip"
    with zipfile.ZipFile(good) as zin, zipfile.ZipFile(method, "w", zipfile.ZIP_STORED) as zout:
        for info in zin.infolist():
            zout.writestr(info.filename, zin.read(info.filename))
    patch_headers(method, member, 8, 10, 99)  # the compression method field
    refused(method, f"member {member} uses compression method 99")
    for path, message in ((encrypted, "is encrypted"), (method, "compression method 99")):
        done = verify_cli(path)
        assert done.returncode == 1 and done.stderr.count("\n") == 1 and message in done.stderr


def test_members_beyond_the_caps_are_refused_before_they_are_inflated(good, tmp_path):
    """The issue's reproduction, scaled down: a listed member of zeros with its right checksum."""
    zeros = forge(good, tmp_path / "zeros.zip", extra=[("tidy/zeros.csv", bytes(8 * B.MB))])
    # 8 MB of zeros deflate about 1000:1: beyond the default ratio cap of 100:1
    text = refused(zeros, "member tidy/zeros.csv inflates")
    assert "above the cap of 100:1 (import_limits.ratio, --max-ratio)" in text
    generous = B.Limits(ratio=10_000)
    assert B.open_bundle(zeros, generous).id  # within every cap: read, in pieces
    refused(zeros, f"member tidy/zeros.csv is {8 * B.MB} bytes uncompressed, above the cap of "
                   "4 MB per member", limits=B.Limits(ratio=10_000, member_mb=4))
    refused(zeros, "above the cap of 6 MB per bundle", limits=B.Limits(ratio=10_000, total_mb=6))
    refused(good, f"member {B.MANIFEST} is", limits=B.Limits(json_mb=0.001))
    # the same from the command line: one line, the cap named
    done = verify_cli(zeros, "--max-ratio", "10000", "--max-member-mb", "4")
    assert done.returncode == 1 and done.stderr.count("\n") == 1
    assert "tidy/zeros.csv" in done.stderr and "4 MB per member" in done.stderr
    assert verify_cli(zeros, "--max-ratio", "10000").returncode == 0
    done = verify_cli(zeros, "--max-ratio", "inf")
    assert done.returncode == 1 and "ratio must be a finite number > 0" in done.stderr


def test_a_large_member_is_hashed_in_pieces_not_held_in_memory(good, tmp_path):
    """64 MB within the caps: the reader's peak memory grows far less than the member (the
    peak of the process's own memory, VmHWM: ru_maxrss keeps the parent's across exec)."""
    big = forge(good, tmp_path / "big.zip", extra=[("tidy/big.csv", bytes(64 * B.MB))])
    script = ("import re, sys, zipfile\nimport algorithms.td3\nfrom analysis import bundle as B\n"
              "def peak():\n"
              "    text = open('/proc/self/status').read()\n"
              "    return int(re.search(r'VmHWM:\\s+(\\d+)', text).group(1))\n"
              "before = peak()\n"
              "B.open_bundle(sys.argv[1], B.Limits(ratio=10_000))\n"
              "streamed = peak() - before\n"
              "zipfile.ZipFile(sys.argv[1]).read('tidy/big.csv')  # the whole member at once\n"
              "print(streamed, peak() - before)\n")
    done = subprocess.run([sys.executable, "-c", script, str(big)], cwd=ROOT,
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    streamed, whole = map(int, done.stdout.split())  # kB
    assert whole > 64 * 1024 and streamed < 16 * 1024, (streamed, whole)


def test_a_header_that_lies_about_the_size_is_refused(good, tmp_path):
    member = f"{RUN}/eval.csv"
    data = bytearray(good.read_bytes())
    info = zipfile.ZipFile(good).getinfo(member)
    at = data.find(b"PK\x01\x02")
    while at >= 0:  # the central directory's uncompressed size, one byte larger
        size = int.from_bytes(data[at + 28: at + 30], "little")
        if data[at + 46: at + 46 + size].decode() == member:
            data[at + 24: at + 28] = (info.file_size + 1).to_bytes(4, "little")
        at = data.find(b"PK\x01\x02", at + 46)
    liar = tmp_path / "liar.zip"
    liar.write_bytes(bytes(data))
    refused(liar, f"member {member}")


def test_a_pinned_id_is_the_bundles_or_it_is_refused(good, tmp_path):
    real = B.open_bundle(good).id
    assert len(real) == 64 and B.open_bundle(good, expected_id=real).id == real
    edited = forge(good, tmp_path / "edited.zip",
                   edit=lambda n, d: d.replace(b",", b";", 1) if n == f"{RUN}/eval.csv" else d)
    assert B.open_bundle(edited).id != real  # self-consistent: only a pin tells it apart
    text = refused(edited, f"not the pinned {real}", expected_id=real)
    assert B.open_bundle(edited).id in text
    done = verify_cli(good)
    assert done.returncode == 0 and done.stdout.strip().endswith(f"; id {real}")
    assert verify_cli(good, "--id", real).returncode == 0
    done = verify_cli(edited, "--id", real)
    assert done.returncode == 1 and done.stderr.count("\n") == 1 and "pinned" in done.stderr
    done = verify_cli(good, "--id", real[:12])
    assert done.returncode == 1 and "64 hexadecimal digits" in done.stderr


def test_the_same_run_twice_is_refused_at_export_and_at_import(results, good, tmp_path):
    twice = tmp_path / "twice"
    shutil.copytree(results / "runs", twice / "runs")
    shutil.copytree(twice / "runs" / "ToyEnv" / "td3" / TAG / "seed0",
                    twice / "runs" / "ToyEnv" / "td3" / TAG / "seeds0-1" / "seed0")
    with pytest.raises(B.BundleError, match=f"{RUN} and {RUN.replace('seed0', 'seeds0-1/seed0')} "
                                            "hold the same run"):
        B.export_bundle(twice, tmp_path / "twice.zip")
    assert not (tmp_path / "twice.zip").exists()
    copy = RUN.replace("seed0", "seeds0-1/seed0")
    with zipfile.ZipFile(good) as z:
        extra = [(n.replace(RUN, copy), z.read(n)) for n in z.namelist() if n.startswith(RUN + "/")]
    both = forge(good, tmp_path / "both.zip", extra=extra,
                 manifest_edit=lambda m: {**m, "runs": m["runs"] + [
                     {**next(r for r in m["runs"] if r["dir"] == RUN), "dir": copy}]})
    refused(both, f"runs {RUN} and {copy} are the same run")
    listed = forge(good, tmp_path / "listed.zip",
                   manifest_edit=lambda m: {**m, "runs": m["runs"] + m["runs"][:1]})
    refused(listed, "lists run")


def test_random_damage_to_a_bundle_ends_in_a_result_or_one_line(good, tmp_path, capsys):
    """A few hundred random byte flips and truncations of the archive, of its manifest (as
    stored), and of a run.json and the CSVs with the checksums recomputed (so they reach the
    parsers): each opens, or is refused in one line; an opened one is tidied without error.
    `verify` (the command line) says the same: OK, or one 'error: ...' line naming the file."""
    import random

    rng = random.Random(27)
    raw = good.read_bytes()
    with zipfile.ZipFile(good) as z:
        members = {n: z.read(n) for n in z.namelist()}
    targets = sorted(n for n in members if n.endswith((".json", ".csv")) and "seed" in n)

    def damage(data: bytes) -> bytes:
        data = bytearray(data)
        if rng.random() < 0.3:
            return bytes(data[: rng.randrange(len(data) + 1)])
        for _ in range(rng.randint(1, 4)):
            data[rng.randrange(len(data))] = rng.randrange(256)
        return bytes(data)

    outcomes = {"opened": 0, "refused": 0}
    for i in range(300):
        path = tmp_path / f"f{i}.zip"
        kind = i % 3
        if kind == 0:
            path.write_bytes(damage(raw))
        elif kind == 1:
            with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED) as z:
                for n, d in members.items():
                    z.writestr(n, damage(d) if n == B.MANIFEST else d)
        else:
            hit = rng.choice(targets)
            forge(good, path, edit=lambda n, d: damage(d) if n == hit else d)
        try:
            bundle = B.open_bundle(path)
        except B.BundleError as err:
            assert "\n" not in str(err) and str(path) in str(err), str(err)
            outcomes["refused"] += 1
            with pytest.raises(SystemExit) as stop:
                B._cli(["verify", str(path)])
            assert stop.value.code == f"error: {err}"
            continue
        outcomes["opened"] += 1
        capsys.readouterr()
        B._cli(["verify", str(path)])
        assert capsys.readouterr().out.startswith(f"{bundle.name}: OK, {len(bundle.runs)} runs")
        records = [{"experiment": "e", "suite": "toy", "task": r.task, "variant": r.variant,
                    "algo": r.algo, "seed": r.seed, "run_dir": r.location} for r in bundle.runs]
        problems = []
        load_runs(records, problems)
        load_diagnostics(records, problems)
        assert all("\n" not in p for p in problems)
    assert outcomes["opened"] > 20 and outcomes["refused"] > 100, outcomes


def test_a_snapshot_never_replaces_a_copy_that_has_gone_further(tmp_path, capsys):
    """A run started over on a new machine (its results folder lost) is behind its committed
    copy until it passes it: the copy is kept, and the record points at it; once the run is
    further along, its files replace the copy."""
    from analysis.snapshot import collect

    def seed_folder(root, steps_done, returns):
        folder = root / "runs" / "Hopper-v5" / "ebp" / "steps2000000-eval5000" / "seed3"
        folder.mkdir(parents=True, exist_ok=True)
        (folder / "run.json").write_text(json.dumps({"algo": "ebp", "steps_done": steps_done}))
        (folder / "eval.csv").write_text("step,return_mean\n" + "".join(
            f"{5000 * i},{r}\n" for i, r in enumerate(returns)))
        return folder

    results, out = tmp_path / "results", tmp_path / "study"
    committed = seed_folder(out, 10_000, [15.6, 20.0, 372.0])
    seed_folder(results, 5_000, [15.6, 20.0])
    records = collect(results, out)
    assert records[0]["run_dir"] == str(committed)
    assert committed.joinpath("eval.csv").read_text().endswith("10000,372.0\n")
    assert "has gone further" in capsys.readouterr().err
    ahead = seed_folder(results, 15_000, [15.6, 20.0, 372.0, 400.0])
    records = collect(results, out)
    assert records[0]["run_dir"] == str(ahead)
    assert committed.joinpath("eval.csv").read_text().endswith("15000,400.0\n")
    assert json.loads(committed.joinpath("run.json").read_text())["steps_done"] == 15_000
