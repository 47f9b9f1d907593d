"""The algorithm registry: name -> agent class, and each algorithm's hyperparameters with their
paper defaults. The training loop's own settings (budget, evaluation, device) live in
LOOP_HYPERPARAMS. The paper's hyperparameter table is generated from here."""
import importlib

ALGORITHMS = {
    "ddpg": "algorithms.ddpg:DDPG",
    "td3": "algorithms.td3:TD3",
    "sac": "algorithms.sac:SAC",
    "bac": "algorithms.bac:BAC",
    "alh": "algorithms.alh:ALH",
    "nnpg": "algorithms.nnpg:NNPG",
    "ebp_ddpg": "algorithms.ebp:EBPDDPG",
    "ebp": "algorithms.ebp:EBP",
}

DISPLAY_NAMES = {"ddpg": "DDPG", "td3": "TD3", "sac": "SAC", "bac": "BAC", "alh": "ALH",
                 "nnpg": "NNPG", "ebp_ddpg": "EBP(DDPG)", "ebp": "EBP"}

LOOP_HYPERPARAMS = {
    "steps": (2_000_000, "environment steps of the run (the paper: 2M)"),
    "eval_every": (5_000, "evaluate every this many environment steps (and at step 0)"),
    "eval_episodes": (10, "deterministic evaluation episodes per evaluation"),
    "diag_every": (1_000, "write the diagnostics (means over this many updates) this often"),
    "buffer_size": (1_000_000, "replay buffer capacity per member"),
    "action_repeat": (1, "action repeat, rewards summed (the EBP authors used 2 on DMC; default 1)"),
    "reward_noise": (0.0, "rate p of Gaussian N(0, 0.01^2) training-reward noise (0.01: every 100 steps)"),
    "checkpoint_every": (50_000, "checkpoint into DIR/checkpoint every this many steps (0: only on "
                                 "SIGTERM/SIGINT); see docs/checkpoint.md"),
    "keep_checkpoint": (False, "keep the final checkpoint after a finished run (default: delete it)"),
    "debug_nan_at_step": (0, "TEST HOOK: poison member 0's reward batch with NaN at this update "
                             "step, to exercise the divergence path (0: off)"),
}


class ConfigError(ValueError):
    """A bad algorithm name, hyperparameter key or value; the message is one line."""


def agent_class(algo: str):
    if algo not in ALGORITHMS:
        raise ConfigError(f"unknown algorithm '{algo}'; known algorithms: {', '.join(ALGORITHMS)}")
    module, name = ALGORITHMS[algo].split(":")
    return getattr(importlib.import_module(module), name)


def defaults(algo: str) -> dict:
    """{key: (default, doc[, allowed values])} of the algorithm and the training loop."""
    return {**agent_class(algo).HYPERPARAMS, **LOOP_HYPERPARAMS}


def parse_value(key, text, default, allowed=None):
    """Convert a --set string to the default's type (ints accept 1e4, bools true/false)."""
    try:
        if isinstance(default, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            value = text.lower() in ("true", "1")
        elif isinstance(default, int):
            number = float(text)
            if number != int(number):
                raise ValueError
            value = int(number)
        elif isinstance(default, float):
            value = float(text)
        else:
            value = text
    except ValueError:
        raise ConfigError(f"bad value '{text}' for '{key}': expected {type(default).__name__}")
    if allowed is not None and value not in allowed:
        raise ConfigError(f"bad value '{text}' for '{key}'; allowed: {', '.join(map(str, allowed))}")
    return value


def resolve(algo: str, overrides: dict) -> dict:
    """The run's hyperparameters: the registry defaults with overrides applied and checked.
    Override values may be strings (from the CLI) or already typed (from a config)."""
    table = defaults(algo)
    hp = {key: entry[0] for key, entry in table.items()}
    for key, value in overrides.items():
        if key not in table:
            raise ConfigError(f"unknown hyperparameter '{key}' for {algo}; valid: {', '.join(table)}")
        default, allowed = table[key][0], (table[key][2] if len(table[key]) > 2 else None)
        text = str(value).lower() if isinstance(value, bool) else str(value)
        hp[key] = parse_value(key, text, default, allowed)
    for key in ("steps", "start_steps", "buffer_size"):
        if hp.get(key, 0) < 0:
            raise ConfigError(f"bad value {hp[key]} for '{key}': must be >= 0")
    for key in ("eval_every", "eval_episodes", "diag_every", "batch_size", "action_repeat", "H",
                "prior_z_clip"):
        if not hp.get(key, 1) > 0:
            raise ConfigError(f"bad value {hp[key]} for '{key}': must be > 0")
    return hp
