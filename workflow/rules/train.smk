# One training process per (task, variant, budget, seed group): `python -m algorithms.train`
# (docs/design.md) writes seed{S}/eval.csv, diagnostics.csv, run.json for every seed of the
# group (and value_profile.csv on ToyEnv, read by the tidy rule). With train.seeds_per_job = 1
# a group is one seed. --diverged-ok: a diverged run keeps its files (status "diverged") and the
# job succeeds, so the tables flag it. A killed job rerun with --rerun-incomplete resumes from
# its checkpoint/seed{S}/ (docs/checkpoint.md). docs/workflow.md has every choice.


rule train:
    input:
        # dated 1970 unless a paused run must go on (the plan's _mark_stages)
        stage=train_stage_marker,
    output:
        TRAIN_OUTPUTS,
    log:
        TRAIN_LOG,
    benchmark:
        TRAIN_BENCHMARK
    params:
        # the plan's (Plan.train_arguments); the shell command below stays as it is: its text is
        # Snakemake's "code" rerun trigger, and a change would retrain every finished run
        algo=train_argument("algo"),
        seeds=train_argument("seeds"),
        steps=train_argument("steps"),
        until=train_argument("until"),
        overrides=train_argument("overrides"),
        track=train_argument("track"),
        out=train_argument("out"),
        device=PLAN.train["device"],
        python=PYTHON,
        pythonpath=PYTHONPATH,
    wildcard_constraints:
        task=WILDCARD_TASK,
        variant=WILDCARD_VARIANT,
        budget=r"steps\d+-eval\d+(-start\d+)?(-ep\d+)?",
        **{s: r"\d+" for s in SLOTS},
    threads: PLAN.train["threads"]
    resources:
        **TRAIN_RESOURCES,
    conda:
        ENV
    shell:
        "OMP_NUM_THREADS={threads} MKL_NUM_THREADS={threads} "
        "PYTHONPATH={params.pythonpath:q}${{PYTHONPATH:+:$PYTHONPATH}} "
        "{params.python:q} -m algorithms.train --algo {params.algo} --task {wildcards.task} "
        "--seed {params.seeds} --steps {params.steps} {params.until} {params.overrides} {params.track} "
        "--out {params.out:q} --threads {threads} --device {params.device} --diverged-ok "
        "> {log:q} 2>&1"
