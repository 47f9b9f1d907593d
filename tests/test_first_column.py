"""The first-column study's interim comparison (studies/first_column/snapshot.py): the steps it
reports, its means and Welch difference by hand, its verdict's minimum of seeds, the figure."""
import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from studies.first_column.snapshot import interim_figure, interim_table


def curves(variant, per_seed: dict, task="Hopper-v5") -> list[dict]:
    """{seed: {step: return}} -> tidy rows."""
    return [{"variant": variant, "task": task, "seed": seed, "step": step, "return": float(r)}
            for seed, points in per_seed.items() for step, r in points.items()]


STEPS = range(25_000, 200_001, 25_000)
# TD3 everywhere to 200K: the table's steps must come from EBP's runs alone
TD3 = {s: {step: step / 250 + (10 * s if step == 50_000 else s) for step in STEPS}
       for s in range(5)}


def test_the_steps_an_ebp_seed_reached_with_welch_by_hand(tmp_path):
    ebp = {0: {25_000: 350, 50_000: 700, 75_000: 1000}, 1: {25_000: 450, 50_000: 720}}
    tidy = pd.DataFrame(curves("td3", TD3) + curves("ebp", ebp))
    out = interim_table(tidy, tmp_path / "interim")
    assert out["step"].tolist() == [25_000, 50_000, 75_000]  # 100K: no EBP seed there
    row = out.set_index("step").loc[50_000]
    x, y = np.array([700.0, 720.0]), np.array([200.0 + 10 * s for s in range(5)])
    assert out.set_index("step").loc[25_000, "td3_mean"] == pytest.approx(102)
    assert row["ebp_mean"] == pytest.approx(710) and row["td3_mean"] == pytest.approx(220)
    se = np.sqrt(x.var(ddof=1) / 2 + y.var(ddof=1) / 5)
    df = se ** 4 / ((x.var(ddof=1) / 2) ** 2 / 1 + (y.var(ddof=1) / 5) ** 2 / 4)
    half = st.t.ppf(0.975, df) * se
    assert (row["low"], row["high"]) == pytest.approx((490 - half, 490 + half))
    assert row["verdict"] == "inconclusive (2 seeds < 5)"
    assert row["ebp_seeds"] == "700; 720" and row["ebp_n"] == 2 and row["td3_n"] == 5
    one = out.set_index("step").loc[75_000]  # one EBP seed: no interval, no verdict
    assert one["ebp_n"] == 1 and one["ebp_mean"] == 1000
    assert np.isnan(one["ebp_low"]) and np.isnan(one["ebp_high"]) and np.isnan(one["low"])
    assert one["verdict"] == "inconclusive (1 seed < 5)"
    text = (tmp_path / "interim.md").read_text()
    assert "| 50K | 700; 720 | 710 [" in text and "(nothing is paired)" in text


def test_five_seeds_give_a_verdict_and_200k_is_a_row(tmp_path):
    ebp = {s: {step: 150 + s if step == 50_000 else 2000 + s for step in STEPS}
           for s in range(5)}
    tidy = pd.DataFrame(curves("td3", TD3) + curves("ebp", ebp))
    out = interim_table(tidy, tmp_path / "interim").set_index("step")["verdict"]
    assert list(out.index) == list(STEPS)  # 25K ... 200K, the last included
    assert out[50_000] == "contradicted" and (out.drop(50_000) == "supported").all()


def test_a_run_without_finite_returns_is_not_called_not_run(tmp_path):
    ebp = {0: {25_000: float("nan")}, 1: {25_000: float("nan")}}
    tidy = pd.DataFrame(curves("td3", TD3) + curves("ebp", ebp))
    row = interim_table(tidy, tmp_path / "interim").iloc[0]
    assert (row["ebp_runs"], row["ebp_n"]) == (2, 0)
    assert row["verdict"] == "no finite return (ebp: 2 runs)"
    assert "(0 of 2 runs)" in (tmp_path / "interim.md").read_text()


def test_no_ebp_run_no_rows_and_the_figure_still_draws(tmp_path):
    tidy = pd.DataFrame(curves("td3", TD3))
    assert interim_table(tidy, tmp_path / "interim").empty
    assert list(pd.read_csv(tmp_path / "interim.csv").columns)[:2] == ["task", "step"]
    assert "No EBP seed on Hopper-v5 has reached 25K yet." in (tmp_path / "interim.md").read_text()
    interim_figure(tidy, tmp_path / "interim.png")
    assert (tmp_path / "interim.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_snapshot_gives_hopper_v4_a_table_of_its_own(tmp_path):
    """A short real TD3 run on Hopper-v4 in the grid's folder layout: the snapshot copies it
    and reads it against the paper's Hopper row in its own table, not in the eight tasks'."""
    import shutil

    from algorithms.train import train
    from studies.first_column import snapshot as snap
    from tests.helpers import small_hp

    hp = small_hp("td3", steps=1000, start_steps=300, eval_every=500, eval_episodes=2,
                  diag_every=500)
    for seed in (0, 1):
        train("td3", "Hopper-v4", [seed], hp,
              tmp_path / "results/runs/Hopper-v4/td3" / snap.BUDGET, progress=False)
    out = tmp_path / "study"
    out.mkdir()
    for name in ("v5_changes.csv", "outside_td3.csv"):
        shutil.copy(snap.HERE / name, out / name)
    tidy = snap.snapshot(tmp_path / "results", out)
    assert set(tidy["task"]) == {"Hopper-v4"}
    assert (out / "runs/Hopper-v4/td3" / snap.BUDGET / "seed1/eval.csv").is_file()
    text = (out / "tables/first_column_v4_vs_paper.md").read_text()
    assert "average gain" not in text and "outside td3 runs" not in text
    assert "| Hopper-v4 | n/a [n/a, n/a] | 0 | 653 ± 169 |" in text  # no 200K step in this run
    assert "v3 -> v4: v5's simulation" in text


def test_every_seed_reads_each_evaluation_step_the_slowest_ebp_seed_has_reached(tmp_path):
    five_k = range(5_000, 200_001, 5_000)
    td3 = {s: {step: step / 250 + s for step in five_k} for s in range(5)}
    # seed 2 stops at 15K, seed 0 at 30K: the every-seed table ends at 15K, the 25K one has 25K
    ebp = {0: {step: 500 for step in range(5_000, 30_001, 5_000)},
           1: {step: 600 for step in range(5_000, 20_001, 5_000)},
           2: {5_000: 40, 10_000: 60, 15_000: 80}}
    tidy = pd.DataFrame(curves("td3", td3) + curves("ebp", ebp))
    out = interim_table(tidy, tmp_path / "every", every=5_000, every_seed=True)
    assert out["step"].tolist() == [5_000, 10_000, 15_000]
    assert (out["ebp_n"] == 3).all() and (out["td3_n"] == 5).all()
    assert out.set_index("step").loc[15_000, "ebp_mean"] == pytest.approx((500 + 600 + 80) / 3)
    assert (out["verdict"] == "inconclusive (3 seeds < 5)").all()
    assert interim_table(tidy, tmp_path / "any")["step"].tolist() == [25_000]
    text = (tmp_path / "every.md").read_text()
    assert "every EBP seed has reached" in text and "3 rows" in text
    assert "| 15K | 500; 600; 80 |" in text


def test_steps_where_both_sides_are_the_same_initial_actors_are_named(tmp_path):
    # before any update both variants evaluate each seed's same initial actor: 5K is one sample
    td3 = {s: {5_000: 10 + s, 10_000: 20 + s} for s in range(5)}
    ebp = {s: {5_000: 10 + s, 10_000: 300 + s} for s in range(5)}
    tidy = pd.DataFrame(curves("td3", td3) + curves("ebp", ebp))
    interim_table(tidy, tmp_path / "every", every=5_000, every_seed=True)
    text = (tmp_path / "every.md").read_text()
    assert "At 5K the two sides read the same return seed by seed" in text
    assert "10K the two" not in text and "5K, 10K" not in text
    verdicts = pd.read_csv(tmp_path / "every.csv").set_index("step")["verdict"]
    assert verdicts[5_000] == "no test (the same initial actors on both sides)"
    assert verdicts[10_000] != verdicts[5_000]
    assert "| 0 [n/a, n/a] | no test" in text
    interim_table(pd.DataFrame(curves("td3", td3) + curves("ebp", {0: {10_000: 20}})),
                  tmp_path / "none", every=5_000, every_seed=True)
    assert "read the same return" not in (tmp_path / "none.md").read_text()
