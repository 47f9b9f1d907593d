"""The paper's headline gain recomputed (analysis/gains.py): the published figures from the
paper's own table, the summary-statistics intervals against the per-seed ones, Welch and Holm
against scipy and a hand computation, and the per-task verdict with the minimum of evidence."""
import numpy as np
import pandas as pd
import pytest
from scipy import stats as st

from analysis import gains, stats
from analysis.tables import load_paper_results

PAPER = "tables/paper/gym_results.csv"
GYM = ["HalfCheetah-v5", "Ant-v5", "Hopper-v5", "Walker2d-v5", "Humanoid-v5",
       "BipedalWalker-v3", "InvertedDoublePendulum-v5", "InvertedPendulum-v5"]


def tidy_of(values: dict, step=200_000) -> pd.DataFrame:
    """{(variant, task): [per-seed returns]} -> a tidy table at one step."""
    rows = [{"variant": v, "task": t, "seed": s, "step": step, "return": float(r)}
            for (v, t), returns in values.items() for s, r in enumerate(returns)]
    return pd.DataFrame(rows, columns=["variant", "task", "seed", "step", "return"])


@pytest.mark.parametrize("step, published", [(200_000, 51.2), (1_000_000, 19.5),
                                             (2_000_000, 26.0)])
def test_the_papers_own_table_gives_its_published_gains(step, published):
    paper = load_paper_results(PAPER)
    out = gains.gain_three_ways(tidy_of({}), paper, GYM, step, reps=2000)
    check = out[out["way"].str.startswith("a)")]
    assert len(check) == 2  # delta-method t and the parametric bootstrap
    assert check["gain"].round(1).tolist() == [published, published]
    assert (check["low"] < published).all() and (check["high"] > published).all()
    assert set(check["n"]) == {10}
    assert out[out["way"].str.startswith("c)")]["cells"].iloc[0] == "no task has both"


def test_the_summary_statistics_gain_equals_the_per_seed_one():
    rng = np.random.default_rng(0)
    xs = [rng.normal(100 + 10 * k, 15, 5) for k in range(3)]
    ys = [rng.normal(80 + 5 * k, 10, 7) for k in range(3)]
    mine = gains.gain_from_summaries([(gains.summary(x), gains.summary(y))
                                      for x, y in zip(xs, ys)])
    theirs = stats.gain_interval(xs, ys)
    assert mine.estimate == pytest.approx(theirs.estimate)
    assert (mine.low, mine.high, mine.df) == pytest.approx((theirs.low, theirs.high, theirs.df))


def test_one_task_gain_by_hand():
    """r = 150/100 = 1.5; var(r) = 1.5^2 (20^2/(10 150^2) + 10^2/(10 100^2)) = 0.0045;
    se of the gain = 100 sqrt(0.0045)."""
    out = gains.gain_from_summaries([((150.0, 20.0, 10), (100.0, 10.0, 10))])
    assert out.estimate == pytest.approx(50.0)
    assert out.se == pytest.approx(100 * np.sqrt(1.5 ** 2 * (400 / 225000 + 100 / 100000)))


def test_baseline_against_the_paper_is_welch_from_summaries_with_holm():
    paper = load_paper_results(PAPER)
    ours = {("td3", "Hopper-v5"): [663, 605, 900, 700, 640],
            ("td3", "Walker2d-v5"): [2000, 2100, 1900, 2050, 1950],
            ("td3", "Ant-v5"): [1000, 1200, 1300]}  # 3 seeds: below the minimum
    out = gains.baseline_vs_paper(tidy_of(ours), paper, ["Hopper-v5", "Walker2d-v5", "Ant-v5",
                                                         "Humanoid-v5"], 200_000, min_seeds=5)
    hop = out[out["task"] == "Hopper-v5"].iloc[0]
    x = np.array(ours[("td3", "Hopper-v5")], dtype=float)
    expected = st.ttest_ind_from_stats(x.mean(), x.std(ddof=1), 5, 653, 169, 10,
                                       equal_var=False)
    assert hop["welch_p"] == pytest.approx(expected.pvalue)
    tested = out[out["holm_p"].notna()]
    assert list(tested["task"]) == ["Hopper-v5", "Walker2d-v5"]  # Ant: 3 < 5 seeds
    assert tested["holm_p"].tolist() == pytest.approx(stats.holm(tested["welch_p"]).tolist())
    verdicts = dict(zip(out["task"], out["verdict"]))
    assert verdicts["Hopper-v5"] == "consistent"
    assert verdicts["Walker2d-v5"] == "ours higher"  # 2000 against 653 +- 154
    assert verdicts["Ant-v5"] == "inconclusive (3 seeds < 5)"
    assert verdicts["Humanoid-v5"] == "not run"
    lo, hi = hop["ours_low"], hop["ours_high"]
    half = st.t.ppf(0.975, 4) * x.std(ddof=1) / np.sqrt(5)
    assert (lo, hi) == pytest.approx((x.mean() - half, x.mean() + half))


@pytest.mark.parametrize("ours, verdict", [
    ([1000] * 5, "the same value (no spread on either side)"),
    ([990] * 5, "ours lower (no spread on either side)"),
    ([999.7] * 5, "the same value (no spread on either side)"),  # the paper's cells are rounded
    ([1000, 1000, 1000, 1000, 990], "consistent"),  # our spread: Welch on it alone
    ([1000] * 3, "inconclusive (3 seeds < 5)"),
])
def test_no_spread_on_either_side_compares_the_values(ours, verdict):
    """InvertedPendulum: the paper's TD3 is 1000 +- 0 at 200K, and every seed of ours may be at
    the 1000 cap too; Welch's t is then 0/0, so no p enters Holm and the verdict compares the
    values. One seed at 990: mean 998, std sqrt(20), se 2, t = -1 with df = 4 (the paper side has
    no variance), p = 2 sf(1, 4) = 0.374."""
    paper = load_paper_results(PAPER)
    out = gains.baseline_vs_paper(tidy_of({("td3", "InvertedPendulum-v5"): ours}), paper,
                                  ["InvertedPendulum-v5"], 200_000, min_seeds=5)
    row = out.iloc[0]
    assert row["verdict"] == verdict
    if len(set(ours)) == 1:
        assert np.isnan(row["welch_p"]) and np.isnan(row["holm_p"])
    else:
        assert row["welch_p"] == pytest.approx(2 * st.t.sf(1.0, 4))


@pytest.mark.parametrize("ebp, verdict", [
    ([2300, 2400, 2200, 2500, 2350], "supported"),
    ([300, 350, 250, 320, 310], "contradicted"),
    ([700, 500, 900, 600, 800], "inconclusive (interval contains 0)"),
    ([2300, 2400, 2200], "inconclusive (3 seeds < 5)"),
    ([2300], "inconclusive (1 seed < 5)"),
])
def test_ebp_above_td3_per_task(ebp, verdict):
    td3 = [663, 605, 700, 640, 690]
    tidy = tidy_of({("ebp", "Hopper-v5"): ebp, ("td3", "Hopper-v5"): td3})
    out = gains.target_above_baseline(tidy, ["Hopper-v5"], 200_000, min_seeds=5,
                                      paper=load_paper_results(PAPER)).iloc[0]
    assert out["verdict"] == verdict
    assert out["method"] == "Welch t (independent seeds)"
    # the paper's Hopper cells (2303 +- 443 against 653 +- 169): a huge effect, few seeds
    assert out["seeds_for_80pct_power"] == stats.seeds_for_power(
        stats.cohens_d(2303, 443, 653, 169))
    if len(ebp) == 5:
        iv = stats.difference_interval([ebp], [td3])
        assert (out["low"], out["high"]) == pytest.approx((iv.low, iv.high))


@pytest.mark.parametrize("ebp, td3, verdict", [
    ([1000] * 5, [1000] * 5, "no difference (no spread on either side)"),
    ([1000] * 5, [990] * 5, "supported (no spread on either side)"),
    ([990] * 5, [1000] * 5, "contradicted (no spread on either side)"),
    ([1000] * 5, [1000, 1000, 1000, 1000, 990], "inconclusive (interval contains 0)"),
])
def test_ebp_above_td3_without_spread_says_so(ebp, td3, verdict):
    """InvertedPendulum: both at the 1000 cap on every seed gives a zero-width interval; the
    verdict says there was no spread rather than reading [0, 0] as an inconclusive interval."""
    tidy = tidy_of({("ebp", "InvertedPendulum-v5"): ebp, ("td3", "InvertedPendulum-v5"): td3})
    out = gains.target_above_baseline(tidy, ["InvertedPendulum-v5"], 200_000, min_seeds=5)
    assert out.iloc[0]["verdict"] == verdict


def test_a_gain_over_cells_without_spread_is_exact():
    out = gains.gain_from_summaries([((1000.0, 0.0, 5), (800.0, 0.0, 5))])
    assert (out.estimate, out.low, out.high, out.se) == pytest.approx((25.0, 25.0, 25.0, 0.0))


def test_the_table_kind_writes_its_files(tmp_path):
    tidy = tidy_of({("td3", "Hopper-v5"): [663, 605, 900, 700, 640],
                    ("ebp", "Hopper-v5"): [2300, 2400, 2200, 2500, 2350]})
    outside = pd.read_csv("studies/first_column/outside_td3.csv")
    versions = dict(pd.read_csv("studies/first_column/v5_changes.csv").values)
    frames = gains.gains_table(tidy, PAPER, ["Hopper-v5"], [200_000], tmp_path / "g",
                               versions=versions, outside=outside, reps=1000)
    text = (tmp_path / "g.md").read_text()
    assert "Tianshou" in text or "tianshou" in text
    assert "healthy bonus" in text and "supported" in text
    for name in ("g.csv", "g_vs_paper.csv", "g_verdict.csv"):
        assert (tmp_path / name).is_file()
    c = frames["gain"][frames["gain"]["way"].str.startswith("c)")].iloc[0]
    assert c["gain"] == pytest.approx(100 * (2350 / 701.6 - 1))
    # beside it the paper's own EBP / TD3 - 1 on Hopper: 2303 / 653 - 1
    assert c["cells"].endswith(f"the paper's own gain on the same tasks: "
                               f"{100 * (2303 / 653 - 1):.1f} %")


def test_the_papers_ebp_over_an_outside_td3():
    """b'): the paper's EBP over another source's TD3, only numbers taken at the step over
    seeds; a baseline mean <= 0 is left out (a ratio across a sign change means nothing)."""
    outside = pd.DataFrame([
        {"source": "s", "env_version": "v3", "task": "Hopper", "step": 200_000, "mean": 1306.0,
         "std": 338.0, "n_seeds": 10, "at_step": True},
        {"source": "s", "env_version": "v3", "task": "BipedalWalker", "step": 200_000,
         "mean": -5.0, "std": 139.0, "n_seeds": 5, "at_step": True},
        {"source": "quoted", "env_version": "v4", "task": "Hopper", "step": 200_000,
         "mean": 3000.0, "std": 10.0, "n_seeds": 3, "at_step": False}])
    out = gains.gain_three_ways(tidy_of({}), load_paper_results(PAPER),
                                ["Hopper-v5", "BipedalWalker-v3"], 200_000, outside=outside)
    rows = out[out["way"].str.startswith("b')")]
    assert list(rows["way"]) == ["b') paper EBP / outside TD3: s"]  # the quoted one is not used
    row = rows.iloc[0]
    assert row["gain"] == pytest.approx(100 * (2303 / 1306 - 1))
    assert row["tasks"] == "Hopper-v5" and "left out (baseline mean <= 0): BipedalWalker-v3" in \
        row["cells"]
    assert f"same tasks: {100 * (2303 / 653 - 1):.1f} %" in row["cells"]


def test_the_papers_td3_against_an_outside_one_is_welch_with_holm():
    outside = pd.DataFrame([
        {"source": "s", "env_version": "v3", "task": t, "step": 200_000, "mean": m, "std": sd,
         "n_seeds": 10, "at_step": True}
        for t, m, sd in [("Hopper", 887.0, 684.0), ("HalfCheetah", 6721.0, 651.0)]])
    out = gains.paper_vs_outside(load_paper_results(PAPER), outside,
                                 ["Hopper-v5", "HalfCheetah-v5"], 200_000)
    hop = st.ttest_ind_from_stats(653, 169, 10, 887, 684, 10, equal_var=False).pvalue
    cheetah = st.ttest_ind_from_stats(4977, 243, 10, 6721, 651, 10, equal_var=False).pvalue
    assert out["welch_p"].tolist() == pytest.approx([hop, cheetah])
    assert out["holm_p"].tolist() == pytest.approx(stats.holm([hop, cheetah]).tolist())
    assert out["paper_is"].tolist() == ["consistent", "lower"]


def test_way_b_again_on_the_tasks_with_the_minimum_of_seeds():
    """While a task has 2-4 seeds, b) over every task says "too few seeds"; the same b) on the
    tasks with 5 seeds follows beside it, with the paper's own gain on those tasks."""
    hopper = [663, 605, 900, 700, 640]
    tidy = tidy_of({("td3", "Hopper-v5"): hopper, ("td3", "Ant-v5"): [1000, 1200]})
    paper = load_paper_results(PAPER)
    out = gains.gain_three_ways(tidy, paper, ["Hopper-v5", "Ant-v5"], 200_000)
    every, full = (out[out["way"] == w].iloc[0] for w in
                   ("b) paper EBP / our TD3", "b) paper EBP / our TD3, the tasks with 5+ seeds"))
    assert every["tasks"] == "Hopper-v5 Ant-v5" and every["evidence"].startswith("too few")
    assert full["tasks"] == "Hopper-v5" and full["evidence"] == "enough"
    assert full["gain"] == pytest.approx(100 * (2303 / np.mean(hopper) - 1))
    assert f"same tasks: {100 * (2303 / 653 - 1):.1f} %" in full["cells"]
    # every task at the minimum, or none: no second row
    for values in ({("td3", "Hopper-v5"): hopper}, {("td3", "Ant-v5"): [1000, 1200]}):
        ways = gains.gain_three_ways(tidy_of(values), paper, ["Hopper-v5", "Ant-v5"],
                                     200_000)["way"]
        assert not ways.str.contains("5\\+ seeds").any()


def test_way_c_on_a_task_the_paper_has_no_cell_for_names_no_paper_gain():
    tidy = tidy_of({("td3", "cheetah-run"): [300, 320, 340], ("ebp", "cheetah-run"): [400, 420, 410]})
    out = gains.gain_three_ways(tidy, load_paper_results(PAPER), ["cheetah-run"], 200_000,
                                reps=500)
    c = out[out["way"].str.startswith("c)")].iloc[0]
    assert c["cells"] == "our per-seed values, both variants"
    assert c["gain"] == pytest.approx(100 * (410 / 320 - 1))


def test_hopper_v4_is_read_against_the_papers_hopper_row_in_a_family_of_its_own():
    paper = load_paper_results(PAPER)
    v4 = paper[paper["task"] == "Hopper-v4"].drop(columns="task").reset_index(drop=True)
    v5 = paper[paper["task"] == "Hopper-v5"].drop(columns="task").reset_index(drop=True)
    assert len(v4) == 24 and v4.equals(v5)  # 8 algorithms x 3 steps, the paper's Hopper-v3
    ours = {("td3", "Hopper-v4"): [663, 605, 900, 700, 640]}
    out = gains.baseline_vs_paper(tidy_of(ours), paper, ["Hopper-v4"], 200_000)
    row = out.iloc[0]
    assert (row["paper_mean"], row["paper_std"]) == (653, 169)
    assert row["holm_p"] == pytest.approx(row["welch_p"])  # one task: Holm changes nothing

