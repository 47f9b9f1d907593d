"""Names shared by the analysis: algorithm display names and order, suites, the paper's task ids
and step labels."""
from __future__ import annotations

import re

# The suite's registry names in the paper's column order (Table tab:mojoco_res).
ALGO_ORDER = ["ddpg", "td3", "sac", "bac", "alh", "nnpg", "ebp_ddpg", "ebp"]

DISPLAY_NAMES = {"ddpg": "DDPG", "td3": "TD3", "sac": "SAC", "bac": "BAC", "alh": "ALH",
                 "nnpg": "NNPG", "ebp_ddpg": "EBP(DDPG)", "ebp": "EBP"}

# The algorithms with a Q-CVAE (the mechanism diagnostics, tables and figures).
QCVAE_ALGOS = ("ebp", "ebp_ddpg")

SUITE_ORDER = ["gym", "gym_v4", "pybullet", "dmc"]
SUITE_DISPLAY = {"gym": "Gym", "gym_v4": "Gym v4 (version check)", "pybullet": "PyBullet",
                 "dmc": "DMControl", "toy": "ToyEnv"}

# The paper ran Gym 0.26 / mujoco-py task versions that no longer load; we run -v5
# (docs/envs.md lists what changed per task). BipedalWalker-v3 is unchanged.
PAPER_TASK_IDS = {
    "HalfCheetah-v3": "HalfCheetah-v5",
    "Ant-v3": "Ant-v5",
    "Hopper-v3": "Hopper-v5",
    "Walker2d-v3": "Walker2d-v5",
    "Humanoid-v3": "Humanoid-v5",
    "BipedalWalker-v3": "BipedalWalker-v3",
    "InvertedDouble-v2": "InvertedDoublePendulum-v5",
    "InvertedPendulum-v2": "InvertedPendulum-v5",
    # the paper's table writes InvertedDouble-v2; the Gym id was InvertedDoublePendulum-v2
    "InvertedDoublePendulum-v2": "InvertedDoublePendulum-v5",
}

GYM_TASKS = list(dict.fromkeys(PAPER_TASK_IDS.values()))

# Tasks read against another task's row of the paper's table: Hopper-v4 (the version check of
# envs.VERSION_CHECK_TASKS) against the paper's Hopper-v3, as Hopper-v5 is.
PAPER_ROW_ALIASES = {"Hopper-v4": "Hopper-v5"}


def display_name(name: str, labels: dict | None = None) -> str:
    """The label of an algorithm or variant: `labels` first, then DISPLAY_NAMES, else itself."""
    if labels and name in labels:
        return labels[name]
    return DISPLAY_NAMES.get(name, name)


def suite_display(suite: str) -> str:
    return SUITE_DISPLAY.get(suite, suite)


def step_label(step: int) -> str:
    """200000 -> '200K', 1000000 -> '1M', 2500000 -> '2.5M', 1234 -> '1234' (the paper's labels)."""
    step = int(step)
    for unit, size in (("M", 1_000_000), ("K", 1_000)):
        if step >= size and (step * 10) % size == 0:
            value = step / size
            return f"{value:g}{unit}"
    return str(step)


def parse_step_label(label) -> int:
    """'200K' -> 200000, '1M' -> 1000000, '2.5M' -> 2500000, '5000' -> 5000 (case-insensitive)."""
    text = str(label).strip().upper()
    match = re.fullmatch(r"([0-9]*\.?[0-9]+)\s*([KM]?)", text)
    if not match:
        raise ValueError(f"not a step label: {label!r}")
    value = float(match.group(1)) * {"": 1, "K": 1_000, "M": 1_000_000}[match.group(2)]
    if value != int(value):
        raise ValueError(f"step label {label!r} is not a whole number of steps")
    return int(value)


def algo_sort_key(name: str):
    """Sort algorithms in the paper's order, unknown names after them alphabetically."""
    return (ALGO_ORDER.index(name), "") if name in ALGO_ORDER else (len(ALGO_ORDER), name)
