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


TD3 = {s: {25_000: 20 + s, 50_000: 200 + 10 * s, 75_000: 300 + s} for s in range(5)}


def test_the_steps_an_ebp_seed_reached_with_welch_by_hand(tmp_path):
    ebp = {0: {25_000: 350, 50_000: 700, 75_000: 1000}, 1: {25_000: 450, 50_000: 720}}
    tidy = pd.DataFrame(curves("td3", TD3) + curves("ebp", ebp))
    out = interim_table(tidy, tmp_path / "interim")
    assert out["step"].tolist() == [25_000, 50_000, 75_000]  # 100K: no EBP seed there
    row = out.set_index("step").loc[50_000]
    x, y = np.array([700.0, 720.0]), np.array([200.0 + 10 * s for s in range(5)])
    assert row["ebp_mean"] == pytest.approx(710) and row["td3_mean"] == pytest.approx(220)
    se = np.sqrt(x.var(ddof=1) / 2 + y.var(ddof=1) / 5)
    df = se ** 4 / ((x.var(ddof=1) / 2) ** 2 / 1 + (y.var(ddof=1) / 5) ** 2 / 4)
    half = st.t.ppf(0.975, df) * se
    assert (row["low"], row["high"]) == pytest.approx((490 - half, 490 + half))
    assert row["verdict"] == "inconclusive (2 seeds < 5)"
    assert row["ebp_seeds"] == "700; 720" and row["ebp_n"] == 2 and row["td3_n"] == 5
    one = out.set_index("step").loc[75_000]  # one EBP seed: no interval, no verdict
    assert one["ebp_n"] == 1 and np.isnan(one["low"]) and one["verdict"].startswith("inconclusive")
    text = (tmp_path / "interim.md").read_text()
    assert "| 50K | 700; 720 | 710 [" in text and "(nothing is paired)" in text


def test_five_seeds_give_a_verdict(tmp_path):
    ebp = {s: {25_000: 400 + s, 50_000: 150 + s} for s in range(5)}
    tidy = pd.DataFrame(curves("td3", TD3) + curves("ebp", ebp))
    out = interim_table(tidy, tmp_path / "interim").set_index("step")["verdict"]
    assert out.to_dict() == {25_000: "supported", 50_000: "contradicted"}


def test_no_ebp_run_no_rows_and_the_figure_still_draws(tmp_path):
    tidy = pd.DataFrame(curves("td3", TD3))
    assert interim_table(tidy, tmp_path / "interim").empty
    interim_figure(tidy, tmp_path / "interim.png")
    assert (tmp_path / "interim.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
