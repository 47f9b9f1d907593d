"""analysis/: tidy loading, the paper's tables, figures and rliable, on small synthetic run
folders with hand-computed answers; and the transcription of the paper's tables."""
import json
import math
import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from analysis import figures, tables, tidy
from analysis.names import (ALGO_ORDER, DISPLAY_NAMES, PAPER_TASK_IDS, parse_step_label,
                            step_label)

ROOT = Path(__file__).resolve().parents[1]
PAPER_DIR = ROOT / "tables" / "paper"
# the paper's text, where a checkout has it beside the project (a clone has none: those tests skip)
PAPER_TEXT_CANDIDATES = [ROOT / "shared" / "paper", ROOT.parent / "shared" / "paper"]


# ----------------------------------------------------------------------- synthetic run folders
def make_run(root, task, variant, seed, steps, returns, status="finished", budget=None,
             suite="gym", algo=None, experiment="main", diagnostics=None, **run_extra):
    folder = Path(root) / experiment / task / variant / f"seed{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    lines = ["step,return_mean,return_std,returns,wall_s"]
    for i, (s, r) in enumerate(zip(steps, returns)):
        lines.append(f"{s},{r},0.5,{r};{r},{10.0 * (i + 1)}")
    (folder / "eval.csv").write_text("\n".join(lines) + "\n")
    run = {"algo": algo or variant, "task": task, "seed": seed, "status": status,
           "hyperparams": {"steps": budget if budget is not None else steps[-1],
                           "start_steps": 10},
           "steps_done": steps[-1], "wall_s": 10.0 * len(steps), "updates_per_s": 100.0,
           "peak_rss_mb": 500.0, "peak_gpu_mb": None, "seeds_in_process": [seed]}
    run.update(run_extra)
    (folder / "run.json").write_text(json.dumps(run))
    if diagnostics is not None:
        diagnostics.to_csv(folder / "diagnostics.csv", index=False)
    return {"experiment": experiment, "suite": suite, "task": task, "variant": variant,
            "algo": algo or variant, "seed": seed, "run_dir": str(folder)}


HC = "HalfCheetah-v5"
STEPS = [0, 100000, 200000]


@pytest.fixture
def runs(tmp_path):
    """ebp: 3 seeds, returns 5, 10, 15 at 100000 and 10, 20, 30 at 200000; td3: 3 seeds,
    1, 1, 4 at 100000 and 1, 2 at 200000 (seed 2 is running, at 100000); sac: 2 seeds with
    budget 100000, 15, 16 at 100000; bac: no runs."""
    records = []
    for seed, final in zip((0, 1, 2), (10.0, 20.0, 30.0)):
        records.append(make_run(tmp_path, HC, "ebp", seed, STEPS, [0.0, final / 2, final]))
    for seed, final in zip((0, 1), (1.0, 2.0)):
        records.append(make_run(tmp_path, HC, "td3", seed, STEPS, [0.0, 1.0, final]))
    records.append(make_run(tmp_path, HC, "td3", 2, STEPS[:2], [0.0, 4.0], status="running",
                            budget=200000))
    for seed in (0, 1):
        records.append(make_run(tmp_path, HC, "sac", seed, STEPS[:2], [0.0, 15.0 + seed]))
    return records


# ------------------------------------------------------------------------------------- tidy
def test_load_runs_columns_values_and_status(runs):
    frame = tidy.load_runs(runs)
    for column in ["experiment", "suite", "task", "variant", "algo", "seed", "step", "return",
                   "wall_s", "status", "diverged"]:
        assert column in frame.columns
    assert len(frame) == 3 * 3 + 2 * 3 + 2 + 2 * 2
    row = frame[(frame.variant == "ebp") & (frame.seed == 1) & (frame.step == 200000)].iloc[0]
    assert row["return"] == 20.0 and row["wall_s"] == 30.0 and row["status"] == "finished"
    assert frame.attrs["problems"] == []
    assert set(frame.loc[(frame.variant == "td3") & (frame.seed == 2), "status"]) == {"running"}


def test_corrupt_inputs_are_reported_and_skipped(tmp_path, runs):
    bad = []
    r = make_run(tmp_path, HC, "ebp", 7, STEPS, [0.0, 1.0, 2.0], experiment="bad")
    eval_csv = Path(r["run_dir"]) / "eval.csv"
    eval_csv.write_text(eval_csv.read_text()[:-12])  # cut the last row short
    bad.append(r)
    r = make_run(tmp_path, HC, "ebp", 8, STEPS, [0.0, 1.0, 2.0], experiment="bad")
    (Path(r["run_dir"]) / "run.json").write_text('{"algo": "ebp", "status": ')
    bad.append(r)
    r = make_run(tmp_path, HC, "ebp", 9, STEPS, [0.0, 1.0, 2.0], experiment="bad")
    (Path(r["run_dir"]) / "eval.csv").unlink()
    bad.append(r)
    r = make_run(tmp_path, HC, "ebp", 10, STEPS, ["x", 1.0, 2.0], experiment="bad")
    bad.append(r)
    problems = []
    frame = tidy.load_runs(runs + bad, problems=problems)
    assert len(problems) == 4 and frame.attrs["problems"] == problems
    assert all(p.startswith("SKIPPED ") and "\n" not in p for p in problems)
    assert "eval.csv" in problems[0] and "fields" in problems[0]
    assert "run.json" in problems[1] and "JSON" in problems[1]
    assert "eval.csv" in problems[2] and "missing" in problems[2]
    assert "not a number" in problems[3]
    assert set(frame["seed"]) == {0, 1, 2}  # the good runs are all there
    cells = tables.results_cells(frame, [200000], ["ebp"], [HC])
    assert cells.iloc[0]["mean"] == 20.0
    out = tidy.write_problems(problems, tmp_path / "problems.txt")
    assert out.read_text().count("\n") == 4


def test_diverged_run_is_kept_and_flagged(tmp_path):
    r = make_run(tmp_path, HC, "ebp", 0, STEPS, [0.0, 1.0, 2.0], status="diverged")
    frame = tidy.load_runs([r])
    assert len(frame) == 3 and frame["diverged"].all()
    assert len(frame.attrs["problems"]) == 1 and frame.attrs["problems"][0].startswith("DIVERGED")
    cells = tables.results_cells(frame, [200000], ["ebp"], [HC])
    assert "diverged" in cells.iloc[0]["note"]


def test_a_run_stopped_by_a_signal_reads_stopped_not_running(tmp_path):
    """run.json "running" with an `interrupted` entry (SIGTERM after a checkpoint; a rerun
    resumes it) is "stopped" in the tidy table, the per-seed table and the results cell's note,
    as the status command and the plan read it (algorithms.stages.recorded_state)."""
    from algorithms.stages import recorded_state

    stopped = make_run(tmp_path, HC, "ebp", 0, STEPS[:2], [0.0, 5.0], status="running",
                       budget=200000, interrupted={"signal": "SIGTERM", "step": 100200})
    running = make_run(tmp_path, HC, "ebp", 1, STEPS[:2], [0.0, 6.0], status="running",
                       budget=200000)
    frame = tidy.load_runs([stopped, running])
    assert dict(frame.groupby("seed")["status"].first()) == {0: "stopped", 1: "running"}
    per_seed = tables.per_seed_table(frame, tmp_path / "per_seed")
    assert list(per_seed["status"]) == ["stopped", "running"]
    note = tables.results_cells(frame, [200000], ["ebp"], [HC]).iloc[0]["note"]
    assert "stopped, at 100000" in note and "running, at 100000" in note
    assert recorded_state({"status": "running"}) == "running"
    assert recorded_state({"status": "running", "interrupted": None}) == "running"
    assert recorded_state({"status": "paused", "interrupted": {"signal": "SIGINT"}}) == "paused"
    assert recorded_state({}) is None


def test_divergence_step_failed_runs_and_lacking_seeds_are_named(tmp_path):
    """The cell names the step the run diverged at (run.json), not its last evaluation; failed
    and diverged runs are in the problems; the cell counts the config's seeds that lack runs."""
    runs = [make_run(tmp_path, HC, "ebp", 0, [0, 100000], [0.0, 1.0], status="diverged",
                     divergence={"step": 150000, "quantity": "critic_loss"}),
            make_run(tmp_path, HC, "ebp", 1, STEPS, [0.0, 1.0, 2.0]),
            make_run(tmp_path, HC, "td3", 0, [0, 100000], [0.0, 1.0], status="failed",
                     error="OSError: [Errno 28] No space left on device")]
    problems = []
    frame = tidy.load_runs(runs, problems)
    assert any(p.startswith("DIVERGED") and "at step 150000" in p for p in problems)
    assert any(p.startswith("FAILED") and "No space left" in p for p in problems)
    cells = tables.results_cells(frame, [200000], ["ebp", "td3"], [HC], expected_seeds=[0, 1, 2])
    ebp, td3 = cells.iloc[0], cells.iloc[1]
    assert "diverged at 150000" in ebp["note"] and "1/3 seeds" in ebp["cell"]
    assert "no run" in ebp["note"]                   # seed 2 was never run
    assert "failed at 100000" in td3["cell"]


def test_load_diagnostics_wide(tmp_path):
    d0 = pd.DataFrame({"step": [1000, 2000], "q_actor": [1.0, 2.0], "q_cvae_max": [3.0, 4.0]})
    d1 = pd.DataFrame({"step": [1000, 2000], "critic_loss": [0.5, np.nan]})
    recs = [make_run(tmp_path, HC, "ebp", 0, STEPS, [0, 1, 2], diagnostics=d0),
            make_run(tmp_path, HC, "td3", 0, STEPS, [0, 1, 2], diagnostics=d1),
            make_run(tmp_path, HC, "sac", 0, STEPS, [0, 1, 2])]  # no diagnostics.csv
    problems = []
    diag = tidy.load_diagnostics(recs, problems)
    assert len(diag) == 4 and {"q_actor", "q_cvae_max", "critic_loss"} <= set(diag.columns)
    assert len(problems) == 1 and "diagnostics.csv" in problems[0]
    ebp = diag[diag.variant == "ebp"]
    assert ebp["q_cvae_max"].tolist() == [3.0, 4.0] and ebp["critic_loss"].isna().all()
    assert math.isnan(diag[diag.variant == "td3"]["critic_loss"].iloc[1])


# ------------------------------------------------------------------------------ results table
def test_results_table_cells_bold_budget_missing(tmp_path, runs):
    frame = tidy.load_runs(runs)
    prefix = tmp_path / "out" / "gym"
    cells = tables.results_table(frame, [100000, 200000], ["td3", "sac", "bac", "ebp"], [HC],
                                 prefix, decimals=1)
    c = cells.set_index(["step", "variant"])
    # ebp at 200000: 10, 20, 30 -> mean 20, population std (ddof 0) sqrt(200/3)
    assert c.loc[(200000, "ebp"), "mean"] == 20.0
    assert c.loc[(200000, "ebp"), "std"] == pytest.approx(math.sqrt(200 / 3))
    assert c.loc[(200000, "ebp"), "cell"] == "20.0 ± 8.2"
    assert c.loc[(200000, "ebp"), "n_seeds"] == 3
    # td3 at 100000: 1, 1, 4 -> mean 2, std sqrt(2); at 200000 only seeds 0, 1 (seed 2 running)
    assert c.loc[(100000, "td3"), "std"] == pytest.approx(math.sqrt(2))
    assert c.loc[(200000, "td3"), "mean"] == 1.5 and c.loc[(200000, "td3"), "n_seeds"] == 2
    assert "(2/3 seeds)" in c.loc[(200000, "td3"), "cell"]
    assert "running, at 100000" in c.loc[(200000, "td3"), "note"]
    # sac's budget is 100000: its 200000 cell is labelled, never filled
    assert c.loc[(200000, "sac"), "cell"] == "n/a (budget 100000)"
    assert math.isnan(c.loc[(200000, "sac"), "mean"])
    assert c.loc[(100000, "sac"), "mean"] == 15.5
    assert c.loc[(200000, "bac"), "cell"] == "missing"
    # best in row: sac (15.5; ebp 10) at 100000, ebp (20) at 200000
    assert c.loc[(100000, "sac"), "best"] and not c.loc[(100000, "ebp"), "best"]
    assert c.loc[(200000, "ebp"), "best"] and c["best"].sum() == 2
    md = (tmp_path / "out" / "gym.md").read_text()
    assert "**20.0 ± 8.2**" in md and "**15.5 ± 0.5**" in md and "n/a (budget 100000)" in md
    assert "| HalfCheetah-v5 | 100K |" in md and "| 200K |" in md and "missing" in md
    tex = (tmp_path / "out" / "gym.tex").read_text()
    assert r"\bf 20.0$\pm$8.2" in tex and r"\multirow{2}{*}{HalfCheetah-v5}" in tex
    csv = pd.read_csv(tmp_path / "out" / "gym.csv")
    assert list(csv.columns[:7]) == ["task", "step", "variant", "mean", "std", "n_seeds", "note"]
    assert len(csv) == 8
    assert not [p for p in (tmp_path / "out").iterdir() if p.name.startswith(".")]


def test_sample_std_option(runs):
    cells = tables.results_cells(tidy.load_runs(runs), [200000], ["ebp"], [HC], ddof=1)
    assert cells.iloc[0]["std"] == pytest.approx(10.0)


def test_ties_are_all_bold(tmp_path):
    recs = [make_run(tmp_path, HC, v, 0, STEPS, [0.0, 1.0, 1000.2]) for v in ("td3", "sac")]
    recs.append(make_run(tmp_path, HC, "ebp", 0, STEPS, [0.0, 1.0, 999.8]))
    cells = tables.results_cells(tidy.load_runs(recs), [200000], ["td3", "sac", "ebp"], [HC])
    assert cells["best"].tolist() == [True, True, True]  # all display as 1000


def test_vs_paper_join_and_difference(tmp_path, runs):
    paper = pd.DataFrame({"task_paper_id": ["HalfCheetah-v3", "HalfCheetah-v3", "HalfCheetah-v3",
                                            "Ant-v3"],
                          "step": ["200K", "200K", "1M", "200K"],
                          "algo": ["ebp", "bac", "ebp", "ebp"],
                          "mean": [25.0, 7.0, 30.0, 9.0], "std": [1.0, 1.0, 1.0, 1.0]})
    prefix = tmp_path / "gym"
    cells = tables.results_table(tidy.load_runs(runs), [200000], ["ebp", "bac"], [HC], prefix,
                                 paper_ref=paper)
    vs = pd.read_csv(f"{prefix}_vs_paper.csv")
    assert len(vs) == 1  # bac: no runs of ours; 1M and Ant: not in our table
    row = vs.iloc[0]
    assert (row.task, row.step, row.variant) == (HC, 200000, "ebp")
    assert row.ours_mean == 20.0 and row.paper_mean == 25.0 and row["diff"] == -5.0
    assert row.rel_diff == pytest.approx(-0.2)
    assert "-20.0%" in Path(f"{prefix}_vs_paper.md").read_text()
    assert cells.attrs["vs_paper"].shape[0] == 1


def test_vs_paper_with_the_transcribed_table(tmp_path, runs):
    tables.results_table(tidy.load_runs(runs), [200000], ["td3", "ebp"], [HC], tmp_path / "g",
                         paper_ref=PAPER_DIR / "gym_results.csv")
    vs = pd.read_csv(tmp_path / "g_vs_paper.csv").set_index("variant")
    assert vs.loc["ebp", "paper_mean"] == 6177 and vs.loc["td3", "paper_mean"] == 4977
    assert vs.loc["ebp", "diff"] == 20.0 - 6177


# ------------------------------------------------------------------------ runtime and hparams
def test_runtime_table(tmp_path):
    r = make_run(tmp_path, HC, "ebp", 0, [0, 100000], [0, 1], wall_s=3600.0, steps_done=100000,
                 updates_per_s=50.0, hyperparams={"steps": 100000, "start_steps": 10000},
                 seeds_in_process=[0, 1])
    r1 = make_run(tmp_path, HC, "ebp", 1, [0, 100000], [0, 1], wall_s=3600.0,
                  steps_done=100000, updates_per_s=50.0,
                  hyperparams={"steps": 100000, "start_steps": 10000}, seeds_in_process=[0, 1])
    r2 = make_run(tmp_path, HC, "td3", 0, [0, 100000], [0, 1], wall_s=1800.0,
                  steps_done=100000, updates_per_s=100.0, peak_gpu_mb=321.0,
                  hyperparams={"steps": 100000, "start_steps": 0})
    bench = tmp_path / "ebp.tsv"
    bench.write_text("s\th:m:s\tmax_rss\tmax_vms\tmax_uss\tmax_pss\tio_in\tio_out\tmean_load\t"
                     "cpu_time\n7200.0\t2:00:00\t1234.5\t2000\t1000\t1100\t0\t0\t99\t7000\n")
    broken = tmp_path / "broken.tsv"
    broken.write_text("nothing here\n")
    json_path = Path(r2["run_dir"]) / "run.json"  # a run.json path works as well as a record
    table = tables.runtime_table([r, r1, json_path, tmp_path / "nope" / "run.json"],
                                 {"ebp": bench, "td3": [broken]}, tmp_path / "runtime",
                                 PAPER_DIR / "runtime.csv")
    t = table.set_index("variant")
    assert t.loc["ebp", "processes"] == 1 and t.loc["ebp", "members_per_process"] == 2
    assert t.loc["ebp", "wall_h"] == 1.0 and t.loc["ebp", "benchmark_wall_h"] == 2.0
    assert t.loc["ebp", "projected_h_from_steps"] == pytest.approx(20.0)
    assert t.loc["ebp", "projected_update_h_from_updates"] == pytest.approx(1990000 / 50 / 3600)
    assert t.loc["ebp", "peak_mem_kind"] == "RSS (CPU)" and t.loc["ebp", "peak_mem_mb"] == 500
    assert t.loc["ebp", "benchmark_max_rss_mb"] == 1234.5
    assert t.loc["td3", "peak_mem_kind"] == "GPU" and t.loc["td3", "peak_mem_mb"] == 321
    assert t.loc["td3", "projected_h_from_steps"] == pytest.approx(10.0)
    assert t.loc["ebp", "paper_runtime_h"] == 11.7 and t.loc["td3", "paper_gpu_mb"] == 448
    assert len(table.attrs["problems"]) == 2
    md = (tmp_path / "runtime.md").read_text()
    assert "Projected 2M steps" in md and "RSS (CPU)" in md and "11.7" in md
    assert (tmp_path / "runtime.tex").stat().st_size > 0


def test_hyperparameter_table(tmp_path):
    registry = {"ebp": {"lr": (3e-4, "learning rate", "> 0"), "H": (10, "policy priors", (1, 5, 10)),
                        "mu": (1.0, "weight"), "tau": (0.005, "target rate", "(0, 1]")},
                "td3": {"lr": (3e-4, "learning rate"), "policy_freq": (2, "delay d", ">= 1")}}
    frame = tables.hyperparameter_table(registry, tmp_path / "hp")
    assert list(frame.columns) == ["hyperparameter", "description", "valid", "td3", "ebp"]
    valid = frame.set_index("hyperparameter")["valid"]
    assert valid["H"] == "one of 1, 5, 10" and valid["tau"] == "in (0, 1]" and valid["mu"] == ""
    f = frame.set_index("hyperparameter")
    assert f.loc["lr", "td3"] == "3e-4" and f.loc["H", "td3"] == "-"
    assert f.loc["mu", "ebp"] == "1.0" and f.loc["tau", "ebp"] == "5e-3"
    assert f.loc["policy_freq", "ebp"] == "-" and f.loc["H", "ebp"] == "10"
    assert f.loc["policy_freq", "description"] == "delay d"
    md = (tmp_path / "hp.md").read_text()
    assert "| policy_freq | 2 | - | >= 1 | delay d |" in md
    assert r"policy\_freq" in (tmp_path / "hp.tex").read_text()


def test_hyperparameter_table_from_the_registry(tmp_path):
    registry = pytest.importorskip("algorithms.registry")
    defaults = {}
    for algo in registry.ALGORITHMS:
        try:
            defaults[algo] = registry.defaults(algo)
        except (ImportError, AttributeError):
            continue
    if not defaults:
        pytest.skip("no algorithm importable yet")
    frame = tables.hyperparameter_table(defaults, tmp_path / "hp")
    assert set(defaults) <= set(frame.columns) and len(frame) >= 1
    assert registry.DISPLAY_NAMES == DISPLAY_NAMES


# ----------------------------------------------------------------- the paper's numbers as data
def _paper_text():
    for folder in PAPER_TEXT_CANDIDATES:
        files = sorted(folder.glob("*.txt")) if folder.is_dir() else []
        if files:
            return files[0].read_text()
    return None


def _latex_rows(tex: str):
    body = tex.split(r"\midrule", 1)[1].split(r"\bottomrule")[0]
    body = body.replace(r"\midrule", " ").replace("\n", " ")
    return [[c.strip() for c in row.split("&")] for row in body.split(r"\\") if row.strip()]


def test_latex_excerpts_are_verbatim_from_the_paper():
    text = _paper_text()
    if text is None:
        pytest.skip("the paper's text is not beside this checkout")
    for name in ("gym_results", "runtime", "hyperparameters"):
        assert (PAPER_DIR / "latex" / f"{name}.tex").read_text().rstrip("\n") in text


def test_gym_results_transcription_matches_every_latex_cell():
    paper = pd.read_csv(PAPER_DIR / "gym_results.csv")
    assert list(paper.columns) == ["task_paper_id", "task", "step", "algo", "mean", "std", "bold"]
    expected, task = {}, None
    for cells in _latex_rows((PAPER_DIR / "latex" / "gym_results.tex").read_text()):
        m = re.match(r"\\multirow\{3\}\{\*\}\{([^}]*)\}", cells[0])
        task = m.group(1) if m else task
        step = {"200K": 200000, "1M": 1000000, "2M": 2000000}[cells[1]]
        assert len(cells) == 2 + len(ALGO_ORDER)
        for algo, cell in zip(ALGO_ORDER, cells[2:]):
            numbers = re.findall(r"-?\d+", cell)
            assert len(numbers) == 2, cell
            expected[(task, step, algo)] = (int(numbers[0]), int(numbers[1]), r"\bf" in cell)
    assert len(expected) == 8 * 3 * 8 == len(paper)
    for row in paper.itertuples():
        assert expected[(row.task_paper_id, row.step, row.algo)] == (row.mean, row.std,
                                                                     bool(row.bold))
        assert row.task == PAPER_TASK_IDS[row.task_paper_id]
    # the paper bolds the row maximum everywhere except InvertedDouble-v2 at 200K, where it
    # bolds EBP's 9356 although BAC has 9359 (docs/analysis.md)
    for (tid, step), g in paper.groupby(["task_paper_id", "step"]):
        is_max = g["mean"] == g["mean"].max()
        if (tid, step) == ("InvertedDouble-v2", 200000):
            assert g.loc[g.bold == 1, "algo"].tolist() == ["ebp"]
            assert g.loc[is_max, "algo"].tolist() == ["bac"]
        else:
            assert (is_max == (g["bold"] == 1)).all(), (tid, step)


def test_runtime_transcription():
    rows = _latex_rows((PAPER_DIR / "latex" / "runtime.tex").read_text())
    gpu = {r[0]: r[1:] for r in rows}["GPU"]
    runtime = {r[0]: r[1:] for r in rows}["Runtime"]
    paper = pd.read_csv(PAPER_DIR / "runtime.csv")
    assert paper["algo"].tolist() == ALGO_ORDER
    assert paper["gpu_mb"].tolist() == [int(c.replace("MB", "")) for c in gpu]
    assert paper["runtime_h"].tolist() == [float(c.replace("h", "")) for c in runtime]


def test_hyperparameter_transcription():
    rows = _latex_rows((PAPER_DIR / "latex" / "hyperparameters.tex").read_text())
    paper = pd.read_csv(PAPER_DIR / "hyperparameters.csv", keep_default_na=False)
    assert len(paper) == len(rows) * len(ALGO_ORDER)
    for cells in rows:
        got = paper[paper["hyperparameter_latex"] == cells[0]].set_index("algo")
        assert len(got) == len(ALGO_ORDER), cells[0]
        for i, algo in enumerate(ALGO_ORDER):
            want = cells[1 + i] if 1 + i < len(cells) else ""
            assert got.loc[algo, "value_latex"] == want, (cells[0], algo)
        if len(cells) - 1 != len(ALGO_ORDER):
            assert got["note"].str.contains("no cell for").all()
    hp = paper.set_index(["hyperparameter", "algo"])["value"]
    assert hp[("Batch size", "bac")] == "512" and hp[("Critic learning rate", "ebp")] == "3e-4"
    assert hp[("Policy update frequency d", "td3")] == "2"


def test_reference_scores_are_sourced_and_consistent(tmp_path):
    ref = pd.read_csv(PAPER_DIR / "reference_scores.csv")
    assert (ref["max_score"] > ref["min_score"]).all()
    assert ref["min_source"].str.len().min() > 10 and ref["max_source"].str.len().min() > 10
    paper = pd.read_csv(PAPER_DIR / "gym_results.csv")
    best = paper[paper.step == 2000000].groupby("task")["mean"].max()
    gym = ref[ref.suite == "gym"].set_index("task")
    assert sorted(gym.index) == sorted(best.index)
    assert (gym.loc[best.index, "max_score"] == best).all()
    rand = pd.read_csv(PAPER_DIR / "random_policy_scores.csv").set_index("task")
    measured = ref[ref.suite.isin(["gym", "gym_v4", "pybullet"])].set_index("task")
    assert (measured["min_score"] == rand.loc[measured.index, "mean"]).all()
    # the version check: v5's simulation, +1 on each terminating step, and every random-action
    # episode of Hopper terminates; its max is Hopper-v5's (both the paper's Hopper-v3 row)
    assert rand.loc["Hopper-v4", "mean"] == pytest.approx(rand.loc["Hopper-v5", "mean"] + 1)
    assert measured.loc["Hopper-v4", "max_score"] == measured.loc["Hopper-v5", "max_score"]
    dmc = ref[ref.suite == "dmc"]
    assert len(dmc) == 8 and (dmc.min_score == 0).all() and (dmc.max_score == 1000).all()
    envs = pytest.importorskip("envs")
    for suite in ("gym", "gym_v4", "pybullet", "dmc"):
        assert set(envs.SUITES[suite]) == set(ref.loc[ref.suite == suite, "task"])
    # the paper-row aliases are the version-check suite's tasks, and a rebuild from the paper
    # table as load_paper_results gives it (alias rows included) writes the same table
    from analysis.names import PAPER_ROW_ALIASES
    from analysis.reference import build_reference_scores
    from analysis.tables import load_paper_results
    assert set(PAPER_ROW_ALIASES) == set(envs.SUITES["gym_v4"])
    build_reference_scores(load_paper_results(PAPER_DIR / "gym_results.csv"),
                           PAPER_DIR / "random_policy_scores.csv", tmp_path / "reference_scores.csv")
    assert ((tmp_path / "reference_scores.csv").read_text()
            == (PAPER_DIR / "reference_scores.csv").read_text())
    from analysis.reference import toy_reward_bounds
    lo, hi = toy_reward_bounds(envs.toy_reward, envs.TOY_STATE_RANGE)
    toy = ref[ref.task == "ToyEnv"].iloc[0]
    steps = envs.max_episode_steps("ToyEnv")
    assert toy.min_score == pytest.approx(steps * lo) and toy.max_score == pytest.approx(steps * hi)


def test_step_labels_and_names():
    assert [step_label(s) for s in (200000, 1000000, 2000000, 2500000, 5000, 1234)] == \
        ["200K", "1M", "2M", "2.5M", "5K", "1234"]
    assert [parse_step_label(x) for x in ("200K", "1M", "2m", "2.5M", 5000)] == \
        [200000, 1000000, 2000000, 2500000, 5000]
    assert [DISPLAY_NAMES[a] for a in ALGO_ORDER] == ["DDPG", "TD3", "SAC", "BAC", "ALH", "NNPG",
                                                      "EBP(DDPG)", "EBP"]
    assert PAPER_TASK_IDS["InvertedDouble-v2"] == "InvertedDoublePendulum-v5"
    assert PAPER_TASK_IDS["InvertedPendulum-v2"] == "InvertedPendulum-v5"


# ------------------------------------------------------------------------------------ figures
def _nonempty(prefix):
    for ext in ("pdf", "png", "csv"):
        path = Path(f"{prefix}.{ext}")
        assert path.is_file() and path.stat().st_size > 0, path
    assert Path(f"{prefix}.png").read_bytes()[:4] == b"\x89PNG"
    assert Path(f"{prefix}.pdf").read_bytes()[:4] == b"%PDF"


def test_learning_curves_and_ablation(tmp_path, runs):
    frame = tidy.load_runs(runs)
    notes = figures.learning_curve_grid(frame, tmp_path / "gym", suite="gym",
                                        tasks=[HC, "Ant-v5"], variants=["td3", "bac", "ebp"],
                                        smooth_window=3)
    _nonempty(tmp_path / "gym")
    assert any("Ant-v5: no runs" in n for n in notes)
    assert any("missing BAC" in n for n in notes)
    data = pd.read_csv(tmp_path / "gym.csv")
    ebp = data[(data.variant == "ebp")].set_index("step")
    # window 3, centred; at the last evaluation only it and its predecessor exist:
    # seed 0 at 200000 = (5 + 10) / 2, seeds 1, 2 = 15, 22.5; at 100000 = (0 + 5 + 10) / 3 ...
    assert ebp.loc[200000, "mean"] == pytest.approx(np.mean([7.5, 15.0, 22.5]))
    assert ebp.loc[100000, "mean"] == pytest.approx(np.mean([5.0, 10.0, 15.0]))
    notes = figures.ablation_figure(frame, tmp_path / "abl", ["td3", "ebp"],
                                    labels={"ebp": r"EBP ($\alpha$=0.11)"})
    _nonempty(tmp_path / "abl")
    empty = tidy.load_runs([])
    figures.learning_curve_grid(empty, tmp_path / "empty", suite="gym")
    _nonempty(tmp_path / "empty")


def test_toy_value_profile(tmp_path):
    s = np.linspace(0, 1000, 11)
    values = pd.concat([pd.DataFrame({"variant": v, "seed": k, "s": s, "value": s * (k + 1) + o})
                        for v, o in (("td3", 0.0), ("ebp", 5.0)) for k in (0, 1)])
    notes = figures.toy_value_profile(values, tmp_path / "toy", reward_fn=lambda x: np.sin(x))
    _nonempty(tmp_path / "toy")
    data = pd.read_csv(tmp_path / "toy.csv")
    row = data[(data.variant == "ebp") & (data.s == 1000)].iloc[0]
    assert row["mean"] == pytest.approx(1500 + 5) and row["true_reward"] == pytest.approx(
        np.sin(1000))
    assert notes == []
    notes = figures.toy_value_profile(values, tmp_path / "toy_none", reward_fn=None,
                                      variants=["ebp", "sac"])
    _nonempty(tmp_path / "toy_none")
    assert any("sac" in n.lower() for n in notes) and any("true reward" in n for n in notes)
    figures.toy_value_profile(values, tmp_path / "toy_auto")  # envs.toy_reward if importable
    _nonempty(tmp_path / "toy_auto")


def test_q_value_evolution(tmp_path):
    def diag(offset):
        return pd.DataFrame({"step": [1000, 2000, 3000], "q_cvae_max": [3.0 + offset] * 3,
                             "q_cvae_mean": [1.0 + offset] * 3, "q_actor": [2.0 + offset] * 3})
    recs = [make_run(tmp_path, HC, "ebp", k, STEPS, [0, 1, 2], diagnostics=diag(k))
            for k in (0, 1)]
    recs.append(make_run(tmp_path, "Ant-v5", "ebp", 0, STEPS, [0, 1, 2],
                         diagnostics=diag(0).drop(columns="q_actor")))
    notes = figures.q_value_evolution(tidy.load_diagnostics(recs), tmp_path / "q")
    _nonempty(tmp_path / "q")
    data = pd.read_csv(tmp_path / "q.csv")
    hc = data[(data.task == HC) & (data.column == "q_cvae_max")]
    assert hc["mean"].tolist() == [3.5] * 3 and hc["std"].tolist() == [0.5] * 3
    assert any("Ant-v5: missing column(s) q_actor" in n for n in notes)
    figures.q_value_evolution(tidy.load_diagnostics([]), tmp_path / "q_empty")
    _nonempty(tmp_path / "q_empty")


# ------------------------------------------------------------------------------------ rliable
def synthetic_scores():
    """Three suites x two tasks x five seeds; ebp always beats td3 and sac (which tie)."""
    rows = []
    for suite, tasks in (("gym", ["A-v5", "B-v5"]), ("pybullet", ["C-v0", "D-v0"]),
                         ("dmc", ["e-run", "f-walk"])):
        for task in tasks:
            for variant, base in (("ebp", 100.0), ("td3", 0.0), ("sac", 0.0)):
                for seed in range(5):
                    for step, frac in ((0, 0.0), (1000, 1.0)):
                        rows.append(dict(experiment="main", suite=suite, task=task,
                                         variant=variant, algo=variant, seed=seed, step=step,
                                         **{"return": frac * (base + seed)}, wall_s=1.0,
                                         status="finished", diverged=False, budget=1000))
    frame = pd.DataFrame(rows)
    ref = pd.DataFrame({"task": ["A-v5", "B-v5", "C-v0", "D-v0", "e-run", "f-walk"],
                        "min_score": 0.0, "max_score": 100.0})
    return frame, ref


def test_final_scores_and_normalisation():
    frame, ref = synthetic_scores()
    scores = figures.final_scores(frame)
    assert len(scores) == 6 * 3 * 5 and (scores.final_step == 1000).all()
    assert scores[(scores.variant == "ebp") & (scores.seed == 3)]["score"].iloc[0] == 103.0
    two = figures.final_scores(frame, last_k=2)
    assert two[(two.variant == "ebp") & (two.seed == 3)]["score"].iloc[0] == 51.5
    early = figures.final_scores(frame, at_step=0)
    assert (early.score == 0).all()
    norm = figures.normalise_scores(scores, ref.iloc[:-1])  # f-walk has no reference
    assert "f-walk" not in set(norm.task)
    assert any("f-walk" in n for n in norm.attrs["notes"])
    assert norm[(norm.variant == "ebp") & (norm.seed == 3)]["normalised"].iloc[0] == 1.03


def test_probability_of_improvement_dominance(tmp_path):
    frame, _ = synthetic_scores()
    frame = frame[~((frame.suite == "dmc") & (frame.variant == "sac"))]  # sac: no dmc runs
    figures.probability_of_improvement_figure(frame, tmp_path / "poi", reps=200)
    _nonempty(tmp_path / "poi")
    poi = pd.read_csv(tmp_path / "poi.csv")
    assert set(poi.suite) == {"gym", "pybullet", "dmc"}
    assert len(poi) == 5  # sac and td3 in two suites, td3 only in dmc
    assert (poi.probability == 1.0).all() and (poi.ci_low == 1.0).all()
    assert (poi.n_tasks == 2).all() and (poi.reps == 200).all()
    texts = []
    for name in ("again1", "again2"):  # seeded right before each rliable call: reproducible
        figures.probability_of_improvement_figure(frame[frame.suite == "gym"], tmp_path / name,
                                                  baselines=["td3"], reps=200)
        texts.append((tmp_path / f"{name}.csv").read_text())
    assert texts[0] == texts[1]
    assert pd.read_csv(tmp_path / "again1.csv")["ci_high"].iloc[0] == 1.0


def test_probability_of_improvement_ties_and_missing(tmp_path):
    frame, _ = synthetic_scores()
    frame = frame[frame.suite != "pybullet"]
    notes = figures.probability_of_improvement_figure(frame, tmp_path / "poi", target="td3",
                                                      baselines=["sac"],
                                                      suites=["gym", "pybullet"], reps=200)
    _nonempty(tmp_path / "poi")
    poi = pd.read_csv(tmp_path / "poi.csv").set_index("suite")
    assert poi.loc["gym", "probability"] == 0.5  # identical scores
    assert math.isnan(poi.loc["pybullet", "probability"]) and any("pybullet" in n for n in notes)


def test_aggregates_and_profiles(tmp_path):
    frame, ref = synthetic_scores()
    frame = frame[~((frame.task == "B-v5") & (frame.variant == "sac"))]
    notes = figures.aggregate_metrics_figure(frame, ref, tmp_path / "agg", reps=200)
    _nonempty(tmp_path / "agg")
    agg = pd.read_csv(tmp_path / "agg.csv").set_index(["suite", "variant", "metric"])
    # dmc: ebp's normalised scores are 1.00..1.04 on both tasks -> median of task means 1.02
    assert agg.loc[("dmc", "ebp", "Median"), "value"] == pytest.approx(1.02)
    assert agg.loc[("dmc", "ebp", "Mean"), "value"] == pytest.approx(1.02)
    assert agg.loc[("dmc", "ebp", "IQM"), "value"] == pytest.approx(1.02)
    assert agg.loc[("dmc", "td3", "IQM"), "value"] == pytest.approx(0.02)
    lo, hi = agg.loc[("dmc", "ebp", "IQM"), ["ci_low", "ci_high"]]
    assert 1.0 <= lo <= 1.02 <= hi <= 1.04
    assert agg.loc[("gym", "ebp", "Mean"), "n_tasks"] == 1  # B-v5 lacks sac
    assert any("B-v5" in n for n in notes)
    figures.performance_profile_figure(frame, ref, tmp_path / "prof", reps=200,
                                       taus=np.linspace(0, 1.1, 12))
    _nonempty(tmp_path / "prof")
    prof = pd.read_csv(tmp_path / "prof.csv")
    ebp = prof[(prof.suite == "dmc") & (prof.variant == "ebp")].set_index("tau")["fraction"]
    assert ebp.iloc[0] == 1.0 and ebp.iloc[-1] == 0.0
    td3 = prof[(prof.suite == "dmc") & (prof.variant == "td3")].set_index("tau")["fraction"]
    assert td3.iloc[1] == 0.0  # tau = 0.1 > every td3 score (0.00..0.04)


def test_rliable_figures_on_no_data(tmp_path):
    empty = tidy.load_runs([])
    _, ref = synthetic_scores()
    figures.probability_of_improvement_figure(empty, tmp_path / "p", reps=50)
    figures.aggregate_metrics_figure(empty, ref, tmp_path / "a", reps=50)
    figures.performance_profile_figure(empty, ref, tmp_path / "f", reps=50)
    for name in "paf":
        _nonempty(tmp_path / name)
