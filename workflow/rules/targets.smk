# Targets: `all` (the default), `tables`, `figures`, `check_outputs` (every table and
# figure file of `all` exists and is non-empty; run it after `all`), and `report` (one HTML page
# of whatever tables and figures exist, the missing ones marked; run it after the others).


localrules:
    all,
    tables,
    figures,
    check_outputs,
    report,
    export,


rule all:
    input:
        PLAN.tidy_outputs(),
        PLAN.table_files(),
        PLAN.figure_files(),
    default_target: True


rule tables:
    input:
        PLAN.tidy_outputs(),
        PLAN.table_files(),


rule figures:
    input:
        PLAN.figure_files(),


rule check_outputs:
    params:
        files=PLAN.table_files() + PLAN.figure_files(),
    log:
        f"{RESULTS}/logs/check_outputs.log",
    conda:
        ENV
    script:
        "../scripts/check_outputs.py"


# No inputs on purpose: the page shows what exists now and marks the rest missing, so building
# it never (re)trains or redraws anything. Rebuild it with --forcerun report (make report).
rule report:
    output:
        f"{RESULTS}/report/index.html",
    params:
        layout=PLAN.report_layout(),
        results=lambda wildcards, output: str(Path(output[0]).parents[1]),
        config=config,
        captions=repo_path("tables/paper/captions.yaml"),
        imported=PLAN.imported_run_jsons(),
    log:
        f"{RESULTS}/logs/report.log",
    conda:
        ENV
    script:
        "../scripts/report.py"


# One checked archive of this config's local runs (analysis/bundle.py, docs/results.md): run
# files, train benchmarks, tidy tables, the config; never checkpoints or logs. The config's
# `export:` block filters it (experiments, variants, tasks). Not part of `all`.
rule export:
    input:
        PLAN.export_inputs(),
    output:
        f"{RESULTS}/export/bundle.zip",
    params:
        results=lambda wildcards, output: str(Path(output[0]).parents[1]),
        run_dirs=PLAN.export_run_dirs(),
        spec=PLAN.export_spec(),
        configs=[str(Path(c).resolve()) for c in workflow.configfiles],
    log:
        f"{RESULTS}/logs/export.log",
    conda:
        ENV
    script:
        "../scripts/export.py"
