"""The stages a run may pause at short of its budget (`until`, docs/checkpoint.md "Stages"),
and the state a run's record (run.json) says it is in. No torch here: the CLI and the plan
check a stage before any work starts, and the status command and the tidy table read states."""


def recorded_state(record):
    """run.json's `status`, except that a run recorded as "running" with an `interrupted` entry
    is "stopped": a signal (SIGTERM / SIGINT) ended its process after a checkpoint, and a rerun
    of its command resumes it (docs/checkpoint.md, "Stopping one job by hand"). None where the
    record has no status."""
    status = record.get("status")
    if status == "running" and isinstance(record.get("interrupted"), dict):
        return "stopped"
    return status


def stage_error(until, hp):
    """Why `until` is not a stage this run may pause at, or None. A stage is a multiple of
    eval_every and diag_every (so its evaluation and diagnostics rows are the straight run's),
    at most the budget; the budget itself is no pause."""
    steps = hp["steps"]
    if isinstance(until, bool) or not isinstance(until, int) or not 1 <= until <= steps:
        return f"bad stage --until {until}: must be an integer in [1, steps = {steps}]"
    if until < steps and (until % hp["eval_every"] or until % hp["diag_every"]):
        return (f"bad stage --until {until}: a pause must be a multiple of eval_every "
                f"({hp['eval_every']}) and diag_every ({hp['diag_every']}), or the budget {steps}")
    return None
