# Snakemake's workflow profile, used by every `snakemake` run from this repository unless
# `--workflow-profile` names another (the SLURM profile repeats this key).
#
# Rerun triggers without `params`: a job whose outputs exist has a run that ended, and the plan
# compares its run.json with the settings its variant asks now, stopping in one line when they
# differ (docs/workflow.md, "Finished runs are checked against the config"). The params trigger
# would instead delete a finished run whenever its command line changed, including when only a
# registry default changed and the config now names the old value to keep the run.
rerun-triggers: [mtime, input, code, software-env]
