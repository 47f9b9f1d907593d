"""The first-column study as it stands (studies/first_column/README.md): every run of the study's
variants under RESULTS/runs/<task>/{td3,ebp}/steps2000000-eval5000/ (finished, paused at a stage
or still running: the tables say which and how far each got) -> a copy of each run's small files
under studies/first_column/runs/ (commit them: checkpoints are not committed) and the study's
tables at 200K under studies/first_column/tables/, with two interim tables on Hopper-v5: every
25K step some EBP seed has reached, and every 5K step each EBP seed has reached. A run committed
under studies/first_column/runs/ whose folder is gone from RESULTS (a fresh checkout) enters with
its committed files. The workflow builds the same `gains` table (`snakemake --cores 2 all
--configfile studies/first_column/config.yaml`) once every run exists.

    python -m studies.first_column.snapshot [RESULTS]      (default results/paper)
"""
from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

HERE = Path(__file__).resolve().parent
BUDGET = "steps2000000-eval5000"
STEP = 200_000
VARIANTS = ("td3", "ebp")
TASKS = ["HalfCheetah-v5", "Ant-v5", "Hopper-v5", "Walker2d-v5", "Humanoid-v5",
         "BipedalWalker-v3", "InvertedDoublePendulum-v5", "InvertedPendulum-v5"]
PAPER = "tables/paper/gym_results.csv"
VERSION_CHECK = "Hopper-v4"  # TD3 on v3's reward with v5's simulation (README, item 12)
INTERIM_TASK = "Hopper-v5"
INTERIM_EVERY = 25_000  # the interim table's steps: every 25K that some EBP seed reached
EVAL_EVERY = 5_000  # the runs' evaluation interval (BUDGET's eval5000)


INTERIM_COLUMNS = ["task", "step", "difference", "low", "high", "method", "verdict"] + [
    f"{variant}_{key}" for variant in VARIANTS
    for key in ("runs", "n", "seeds", "mean", "low", "high")]


def interim_steps(tidy: pd.DataFrame, task: str, every: int, every_seed: bool) -> list[int]:
    """The multiples of `every` up to 200K that some EBP seed on `task` has evaluated, or with
    `every_seed` that each EBP seed on it has (the last step each seed reached, the lowest)."""
    ebp = tidy[(tidy["task"] == task) & (tidy["variant"] == "ebp")]
    if ebp.empty:
        return []
    last = ebp.groupby("seed")["step"].max()
    reached = last.min() if every_seed else last.max()
    return list(range(every, min(reached, STEP) + 1, every))


def interim_table(tidy: pd.DataFrame, out_prefix, task: str = INTERIM_TASK,
                  every: int = INTERIM_EVERY, every_seed: bool = False) -> pd.DataFrame:
    """EBP against TD3 on `task` at every `every` step up to 200K that an EBP seed has reached
    (with `every_seed`, that every EBP seed has reached), while the EBP runs are on their way:
    each side's runs and finite returns, means with t-intervals, the Welch difference and its
    verdict with the minimum of seeds (analysis.gains.target_above_baseline, the 200K table's
    own). Writes OUT_PREFIX.{md,csv}."""
    from analysis import stats
    from analysis.gains import fmt, per_seed_at, target_above_baseline
    from analysis.io import write_csv, write_text
    from analysis.tables import markdown_table

    on_task = tidy[tidy["task"] == task]
    steps = interim_steps(tidy, task, every, every_seed)
    rows, equal = [], []  # equal: the steps where both sides' per-seed returns are the same
    for step in steps:
        row = target_above_baseline(tidy, [task], step).iloc[0].to_dict()
        sides = {variant: per_seed_at(tidy, variant, task, step) for variant in VARIANTS}
        if len(sides["ebp"]) and len(sides["ebp"]) == len(sides["td3"]) \
                and np.array_equal(sides["ebp"], sides["td3"]):
            equal.append(step)
            row.update(low=float("nan"), high=float("nan"),  # no interval for one sample
                       verdict="no test (the same initial actors on both sides)")
        for variant in VARIANTS:
            values = sides[variant]  # the finite returns
            runs = on_task.loc[(on_task["variant"] == variant) & (on_task["step"] == step),
                               "seed"].nunique()
            iv = stats.mean_interval([values]) if len(values) else None
            row.update({f"{variant}_runs": runs, f"{variant}_n": len(values),
                        f"{variant}_seeds": "; ".join(fmt(v) for v in values),
                        f"{variant}_mean": iv.estimate if iv else float("nan"),
                        f"{variant}_low": iv.low if iv else float("nan"),
                        f"{variant}_high": iv.high if iv else float("nan")})
            if runs > len(values) and row["verdict"] == "not run":
                row["verdict"] = f"no finite return ({variant}: {runs} runs)"
        rows.append(row)
    frame = pd.DataFrame(rows, columns=INTERIM_COLUMNS)
    write_csv(f"{out_prefix}.csv", frame)

    def cell(r, variant):
        n, runs = r[f"{variant}_n"], r[f"{variant}_runs"]
        return (f"{fmt(r[f'{variant}_mean'])} [{fmt(r[f'{variant}_low'])}, "
                f"{fmt(r[f'{variant}_high'])}] ({n}{'' if n == runs else f' of {runs} runs'})")

    table = markdown_table(
        ["step", "EBP per seed", "EBP mean [t 95%] (n)", "TD3 per seed", "TD3 mean [t 95%] (n)",
         "EBP - TD3 [Welch t 95%]", "verdict"],
        [[f"{r['step'] // 1000}K", r["ebp_seeds"] or "-", cell(r, "ebp"), r["td3_seeds"] or "-",
          cell(r, "td3"), f"{fmt(r['difference'])} [{fmt(r['low'])}, {fmt(r['high'])}]",
          r["verdict"]] for r in rows]) if rows else \
        f"No EBP seed on {task} has reached {every // 1000}K yet."
    which = ("every EBP seed has reached (the step the slowest seed has evaluated bounds it)"
             if every_seed else "an EBP seed has reached")
    write_text(f"{out_prefix}.md", "\n".join([
        f"# EBP against TD3 on {task} on the way to 200K (interim"
        f"{', every seed' if every_seed else ''})", "",
        f"Every {every // 1000}K step that {which}: {len(rows)} rows. Each evaluation is "
        "the mean return of 10 episodes; the two variants' runs are separate runs under the "
        "same seed numbers, compared as independent samples (nothing is paired). A verdict "
        "needs 5 seeds per variant. The rows read the same runs at several steps, and no verdict here is corrected for their number: the study's "
        "verdict is the 200K row of first_column_gains.md. EBP starts learning at 10K, TD3 at "
        "25K (the paper's Table), so at one environment step EBP has made more updates (at 50K "
        "40K against 25K).", *equal_sides_note(equal), "", table, ""]))
    return frame


def equal_sides_note(equal: list[int]) -> list[str]:
    """A sentence naming the steps where both sides read the same returns seed by seed: before
    either variant's first update each seed evaluates the same initial actor under both, so
    there the two sides are one sample, not two independent ones."""
    if not equal:
        return []
    return ["", f"At {', '.join(f'{s // 1000}K' for s in equal)} the two sides read the same "
            "return seed by seed: before any update each seed evaluates the same initial actor "
            "under both variants, so there the sides are not independent: the Welch interval "
            "does not apply and the row has no verdict."]


def interim_figure(tidy: pd.DataFrame, out_path, task: str = INTERIM_TASK) -> None:
    """Every seed's learning curve of TD3 and EBP on `task` (one thin line a seed: with 2-5
    seeds a mean and band would hide how far apart they are) and the paper's 200K cells, mean
    +- std over its 10 seeds. Written as PNG (deterministic, unlike a PDF's creation date)."""
    import analysis.figures  # noqa: F401  (selects matplotlib's Agg backend first)
    import matplotlib.pyplot as plt

    from analysis.io import write_atomic
    from analysis.names import display_name
    from analysis.style import style_of
    from analysis.tables import load_paper_results

    paper = load_paper_results(PAPER)
    fig, ax = plt.subplots(figsize=(6.0, 3.6))
    for offset, variant in zip((3000, 7000), VARIANTS):
        color = style_of(variant).color
        runs = tidy[(tidy["task"] == task) & (tidy["variant"] == variant)]
        for k, (seed, run) in enumerate(runs.sort_values("step").groupby("seed")):
            ax.plot(run["step"], run["return"], color=color, lw=0.8, alpha=0.75,
                    label=f"{display_name(variant)} (ours, {runs['seed'].nunique()} seeds)"
                    if k == 0 else None)
        cell = paper[(paper["task"] == task) & (paper["algo"] == variant)
                     & (paper["step"] == STEP)]
        if len(cell):
            ax.errorbar(STEP + offset, cell["mean"].iloc[0], yerr=cell["std"].iloc[0], fmt="o",
                        color=color, ms=5, capsize=3, markeredgecolor="black",
                        label=f"{display_name(variant)}, the paper at 200K (mean ± std, n = 10)")
    ax.set_xlim(0, STEP + 12000)
    ax.set_xlabel("environment steps", fontsize=8)
    ax.set_ylabel("average return (10 episodes)", fontsize=8)
    ax.set_title(f"{task}: every seed, on the way to 200K", fontsize=10)
    ax.tick_params(labelsize=7)
    ax.xaxis.set_major_formatter(plt.FuncFormatter(lambda x, _: f"{x / 1000:g}K"))
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    write_atomic(Path(out_path), lambda f: fig.savefig(f, format="png", dpi=150), mode="wb")
    plt.close(fig)


def version_check_table(tidy, out_prefix, versions, outside) -> pd.DataFrame:
    """TD3 on Hopper-v4 at 200K against the paper's Hopper TD3 (README item 12): the first
    section of the gains table alone, its Holm family this one task. (The gains table's other
    sections would show the paper's Hopper EBP and the outside v3 runs under Hopper-v4.)"""
    from analysis.gains import baseline_vs_paper, baseline_vs_paper_lines
    from analysis.io import write_csv, write_text
    from analysis.tables import load_paper_results

    vs = baseline_vs_paper(tidy, load_paper_results(PAPER), [VERSION_CHECK], STEP,
                           versions=versions, outside=outside)
    write_csv(f"{out_prefix}.csv", vs)
    write_text(f"{out_prefix}.md", "\n".join(
        [f"# {VERSION_CHECK}, the version check, at step {STEP}", "",
         *baseline_vs_paper_lines(vs), ""]))
    return vs


def snapshot(results="results/paper", out=HERE) -> pd.DataFrame:
    from analysis.gains import gains_table
    from analysis.snapshot import collect
    from analysis.tables import per_seed_table
    from analysis.tidy import load_runs

    def ours(found):
        return [r for r in found
                if r["variant"] in VARIANTS and Path(r["run_dir"]).parts[-2] == BUDGET]

    def key(record):
        return record["task"], record["variant"], record["seed"]

    records = ours(collect(results))
    # a run committed here whose folder is no longer under RESULTS (a fresh machine: the results
    # folder and its checkpoints are not in git) keeps its committed files as its record
    present = {key(r) for r in records}
    committed = [r for r in ours(collect(out)) if key(r) not in present]
    if not records and not committed:
        sys.exit(f"error: no run of {', '.join(VARIANTS)} under {results}/runs/*/*/{BUDGET} "
                 f"or {out}/runs")
    copied = [r for r in ours(collect(results, out)) if key(r) in present]  # copies their files
    tidy = load_runs(copied + committed)
    (out / "tables").mkdir(exist_ok=True)
    versions = dict(pd.read_csv(HERE / "v5_changes.csv").values)
    outside = pd.read_csv(HERE / "outside_td3.csv")
    gains_table(tidy, PAPER, TASKS, [STEP], out / "tables" / "first_column_gains",
                versions=versions, outside=outside)
    if (tidy["task"] == VERSION_CHECK).any():  # item 12's runs, a Holm family of their own
        version_check_table(tidy, out / "tables" / "first_column_v4_vs_paper", versions, outside)
    per_seed_table(tidy, out / "tables" / "first_column_per_seed")
    interim_table(tidy, out / "tables" / "first_column_interim")
    # every evaluation step all EBP seeds share (README item 18), uncorrected like the above
    interim_table(tidy, out / "tables" / "first_column_interim_every_seed", every=EVAL_EVERY,
                  every_seed=True)
    interim_figure(tidy, out / "tables" / "first_column_interim.png")
    return tidy


if __name__ == "__main__":
    if len(sys.argv) > 2 or sys.argv[1:] and not Path(sys.argv[1]).is_dir():
        sys.exit(f"error: {' '.join(sys.argv[1:])!r} is not a results folder; usage: python -m "
                 "studies.first_column.snapshot [RESULTS] (default results/paper, which may be "
                 "missing: the committed runs alone)")
    tidy = snapshot(*sys.argv[1:2])
    print(f"{tidy.groupby(['task', 'variant', 'seed']).ngroups} runs summarised into "
          f"{HERE.relative_to(Path.cwd()) if HERE.is_relative_to(Path.cwd()) else HERE}")
