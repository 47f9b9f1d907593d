"""The stages a run may pause at short of its budget (`until`, docs/checkpoint.md "Stages").
No torch here: the CLI and the plan check a stage before any work starts."""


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
