"""Figures a reader trusts at a glance (analysis.style, analysis.figures): one style per variant
in every figure, point estimates drawn even for zero-width intervals, the evidence behind a
panel on its face, and the sample-efficiency curves against a direct rliable call."""
import numpy as np
import pandas as pd
import pytest
from matplotlib import pyplot as plt

from analysis import figures, style

REF = "tables/paper/reference_scores.csv"


def tidy(variants=("ebp", "td3"), tasks=("HalfCheetah-v5", "Ant-v5"), seeds=(0, 1, 2),
         steps=(0, 5000, 10000), better=("ebp",)):
    rows = []
    for v in variants:
        for t in tasks:
            for s in seeds:
                for step in steps:
                    value = step / 10 * (2.0 if v in better else 1.0) + s
                    rows.append({"experiment": "e", "suite": "gym", "task": t, "variant": v,
                                 "algo": v.split("-")[0], "seed": s, "step": step,
                                 "return": value, "status": "finished", "diverged": False,
                                 "budget": max(steps)})
    return pd.DataFrame(rows)


def test_a_variant_has_one_style_whatever_is_drawn_beside_it():
    assert style.style_of("ebp").color == style.ALGO_COLORS["ebp"]
    alone = style.style_of("ebp-alpha0.05")
    assert alone == style.style_of("ebp-alpha0.05")  # stable, by name
    assert alone.color != style.ALGO_COLORS["ebp"] and alone.linestyle != "-"
    assert style.base_algorithm("ebp_ddpg-x") == "ebp_ddpg" and style.base_algorithm("td3-d1") == "td3"
    assert style.base_algorithm("my-plugin") is None
    assert style.style_of("my-plugin").color in style.PALETTE
    # the same colour in two figures with different companions and orders
    assert figures._colors(["td3-ln", "ebp"])["td3-ln"] == figures._colors(["ddpg", "td3-ln"])["td3-ln"]


def test_overrides_from_a_config():
    style.set_overrides({"mine": {"color": "#123456", "linestyle": ":"}})
    try:
        assert style.style_of("mine") == style.Style("#123456", ":")
    finally:
        style.set_overrides({})


def test_learning_curves_and_rliable_figures_use_the_same_colour(tmp_path, monkeypatch):
    seen = {}
    real_plot = plt.Axes.plot

    def spy(self, *args, **kwargs):
        if "label" in kwargs and "color" in kwargs:
            seen.setdefault(kwargs["label"], set()).add(kwargs["color"])
        return real_plot(self, *args, **kwargs)
    monkeypatch.setattr(plt.Axes, "plot", spy)
    frame = tidy(variants=("ebp", "ebp-H5", "td3"))
    figures.learning_curve_grid(frame, tmp_path / "lc", tasks=["HalfCheetah-v5"],
                                variants=["td3", "ebp-H5", "ebp"])
    figures.sample_efficiency_figure(frame, REF, tmp_path / "se", reps=50)
    for label in ("EBP", "TD3", "ebp-H5"):
        assert len(seen[label]) == 1, (label, seen[label])


def test_a_zero_width_interval_still_shows_its_point_and_the_evidence(tmp_path):
    frame = tidy(seeds=(0, 1))  # EBP wins every comparison: P = 1 with interval [1, 1]
    figures.probability_of_improvement_figure(frame, tmp_path / "poi", reps=100)
    poi = pd.read_csv(tmp_path / "poi.csv")
    assert poi["probability"].iloc[0] == 1.0 and poi["ci_low"].iloc[0] == 1.0
    fig, ax = plt.subplots()
    figures._interval_panel(ax, ["TD3"], [1.0], [1.0], [1.0], "P", lambda _: "red")
    markers = [line for line in ax.get_lines() if line.get_marker() == "D"]
    assert len(markers) == 1 and list(markers[0].get_xdata()) == [1.0]
    ticks = [line for line in ax.get_lines() if line.get_linewidth() == 3]
    assert ticks, "the zero-width interval gets a tick"
    ax.set_title("Gym")
    figures._evidence_note(ax, 2, [2, 2])
    title = ax.get_title()
    assert title.startswith("Gym\n2 task(s); runs per task: 2\n") and "not to be trusted" in title
    plt.close(fig)


def test_sample_efficiency_equals_a_direct_rliable_call(tmp_path):
    from rliable import library as rly
    from rliable import metrics

    frame = tidy(steps=(0, 2500, 5000, 7500, 10000))
    figures.sample_efficiency_figure(frame, REF, tmp_path / "se", reps=200, seed=3)
    drawn = pd.read_csv(tmp_path / "se.csv")
    steps, scores, _ = figures.sample_efficiency_scores(
        frame, REF, ["ebp"], ["Ant-v5", "HalfCheetah-v5"])
    assert steps == [0, 2500, 5000, 7500, 10000] and scores["ebp"].shape == (3, 2, 5)
    np.random.seed(3)
    point, ci = rly.get_interval_estimates(
        {"ebp": scores["ebp"]},
        lambda x: np.array([metrics.aggregate_iqm(x[..., j]) for j in range(x.shape[-1])]),
        reps=200)
    mine = drawn[drawn["variant"] == "ebp"].sort_values("step")
    np.testing.assert_allclose(mine["iqm"], point["ebp"])
    np.testing.assert_allclose(mine["ci_low"], ci["ebp"][0])
    np.testing.assert_allclose(mine["ci_high"], ci["ebp"][1])
    assert (mine["n_runs"] == 3).all() and (mine["n_tasks"] == 2).all()
    assert (tmp_path / "se.png").stat().st_size > 0


def test_sample_efficiency_without_common_steps_says_so(tmp_path):
    frame = tidy()
    frame = frame[~((frame["variant"] == "td3") & (frame["step"] > 0))]
    frame = frame[~((frame["variant"] == "ebp") & (frame["step"] == 0))]
    notes = figures.sample_efficiency_figure(frame, REF, tmp_path / "se", reps=20)
    assert any("no sample-efficiency curve" in n for n in notes)


def test_a_vs_paper_table_without_common_steps_is_a_note_naming_both(tmp_path):
    from analysis import tables

    frame = tidy(variants=("ebp",), tasks=("HalfCheetah-v5",))
    tables.results_table(frame, [5000, 10000], ["ebp"], ["HalfCheetah-v5"], tmp_path / "r",
                         paper_ref="tables/paper/gym_results.csv")
    text = (tmp_path / "r_vs_paper.md").read_text()
    assert "|" not in text  # no empty table
    assert "the paper reports steps 200K, 1M, 2M, this table steps 5K, 10K" in text


def test_runtimes_say_the_widths_they_were_measured_at():
    from analysis.tables import measured_at

    assert measured_at({"hidden": 64, "cvae_hidden": 64, "batch_size": 128}) == \
        "hidden 64, cvae_hidden 64, batch 128 (not the paper's)"
    assert measured_at({"hidden": 256, "cvae_hidden": 750, "batch_size": 256}) == \
        "hidden 256, cvae_hidden 750, batch 256"
    assert measured_at({"hidden": 512, "batch_size": 512, "bee_lambda": 0.5}) == \
        "hidden 512, batch 512"


def test_paper_width_projection_from_the_measured_benchmark(tmp_path):
    import json

    from analysis.tables import paper_width_projection

    speeds = tmp_path / "speeds.json"
    speeds.write_text(json.dumps({"results": {"td3": {"updates_per_s_cpu": 100.0}}}))
    table = pd.DataFrame({"variant": ["td3", "ebp", "td3-d1"]})
    hours = paper_width_projection(table, speeds, 2_000_000)
    # TD3 starts updating after its 25k random steps: (2e6 - 25e3) / 100 per s / 3600
    assert hours[0] == pytest.approx((2_000_000 - 25_000) / 100 / 3600)
    assert np.isnan(hours[1]) and np.isnan(hours[2])  # no measurement / not a built-in
