"""The algorithm registry: name -> agent class, and each algorithm's hyperparameters with their
paper defaults. The training loop's own settings (budget, evaluation, device) live in
LOOP_HYPERPARAMS. The paper's hyperparameter table is generated from here."""
import hashlib
import importlib
import json
import math
import re
import sys
from pathlib import Path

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
    "steps": (2_000_000, "environment steps of the run (the paper: 2M)", ">= 1"),
    "eval_every": (5_000, "evaluate every this many environment steps (and at step 0)", ">= 1"),
    "eval_episodes": (10, "deterministic evaluation episodes per evaluation", ">= 1"),
    "diag_every": (1_000, "write the diagnostics (means over this many updates) this often",
                   ">= 1"),
    "buffer_size": (1_000_000, "replay buffer capacity per member", ">= 1"),
    "action_repeat": (1, "action repeat, rewards summed (the EBP authors used 2 on DMC; default 1)",
                      ">= 1"),
    "reward_noise": (0.0, "rate p of Gaussian N(0, 0.01^2) training-reward noise (0.01: every 100 steps)",
                     "[0, 1]"),
    "update_start": ("start_steps", "first update: once start_steps random steps are done (the "
                     "paper's Table), or once the buffer holds one batch (the SAC/BAC reference "
                     "code; random actions still until start_steps)", ("start_steps", "batch")),
    "checkpoint_every": (50_000, "checkpoint into DIR/checkpoint every this many steps (0: only on "
                                 "SIGTERM/SIGINT); see docs/checkpoint.md", ">= 0"),
    "checkpoint_minutes": (10.0, "also checkpoint once this many minutes of wall-clock passed "
                                 "since the last checkpoint (0: off), so a killed run loses "
                                 "minutes, not steps; not part of a run's identity", ">= 0"),
    "keep_checkpoint": (False,
                        "keep the final checkpoint after a finished run (default: delete it)"),
    "debug_nan_at_step": (0, "TEST HOOK: poison member 0's reward batch with NaN at this update "
                             "step, to exercise the divergence path (0: off)", ">= 0"),
}


class ConfigError(ValueError):
    """A bad algorithm name, hyperparameter key or value; the message is one line."""


def agent_class(algo: str):
    """A built-in short name, or 'package.module:Class' of a plug-in (algorithms/plugin.py)."""
    if algo in ALGORITHMS:
        module, name = ALGORITHMS[algo].split(":")
        return getattr(importlib.import_module(module), name)
    if ":" not in algo:
        raise ConfigError(f"unknown algorithm '{algo}'; known algorithms: {', '.join(ALGORITHMS)}, "
                          f"or a plug-in as 'package.module:Class'")
    cls = load_plugin_class(algo)
    check_hyperparams(algo, getattr(cls, "HYPERPARAMS", None))
    # imported only now: it imports torch (1.3 s), which refusing a plug-in not installed here
    # (its runs come from bundles) never needs
    from algorithms.plugin import PluginError, as_agent_class
    try:
        return as_agent_class(algo, cls)
    except PluginError as error:
        raise ConfigError(str(error)) from None


PLUGIN_NAME = re.compile(r"^[A-Za-z_][\w.]*:[A-Za-z_]\w*$")


def load_plugin_class(spec: str):
    """'package.module:Class' -> the class as its module defines it. ConfigError (one line) if
    the module does not import or the class is missing. Its HYPERPARAMS are checked by
    check_hyperparams, then algorithms.plugin.as_agent_class makes it an agent."""
    if not PLUGIN_NAME.match(spec):
        raise ConfigError(f"'{spec}' is neither a built-in algorithm nor 'package.module:Class'")
    module_name, class_name = spec.split(":")
    try:
        module = importlib.import_module(module_name)
    except Exception as error:  # noqa: BLE001 (any import failure is the plug-in's fault)
        detail = " ".join(f"{type(error).__name__}: {error}".split())
        raise ConfigError(f"plug-in module '{module_name}' does not import ({detail}); is its "
                          f"folder on PYTHONPATH (CLI) or in the config's `plugins:`?") from None
    cls = getattr(module, class_name, None)
    if not isinstance(cls, type):
        raise ConfigError(f"plug-in module '{module_name}' has no class '{class_name}'")
    return cls


LOOP_READS = ("start_steps", "batch_size")  # the loop's own keys that an algorithm declares


def check_hyperparams(spec, table):
    """A plug-in's HYPERPARAMS in the built-ins' format, or ConfigError naming the first bad
    entry (docs/own_algorithm.md)."""
    if not isinstance(table, dict):
        raise ConfigError(f"plug-in '{spec}': HYPERPARAMS must be a dict "
                          f"{{key: (default, doc[, valid range or set])}}")
    for key in LOOP_READS:
        if key not in table:
            raise ConfigError(f"plug-in '{spec}': HYPERPARAMS lacks '{key}', which the training "
                              f"loop reads (docs/own_algorithm.md)")
    for key, entry in table.items():
        where = f"plug-in '{spec}': HYPERPARAMS['{key}']"
        if key in LOOP_HYPERPARAMS:
            raise ConfigError(f"{where}: '{key}' is a training-loop setting; set it with --set")
        if (not isinstance(entry, tuple) or len(entry) not in (2, 3)
                or not isinstance(entry[1], str)):
            raise ConfigError(f"{where} must be (default, doc) or (default, doc, valid)")
        default = entry[0]
        if not isinstance(default, (bool, int, float, str)):
            raise ConfigError(f"{where}: default {default!r} is not a bool, int, float or str")
        if len(entry) == 3:
            valid = entry[2]
            if isinstance(valid, str):
                try:
                    ok = isinstance(default, bool) or in_range(default, valid)
                except (ValueError, TypeError):
                    raise ConfigError(f"{where}: '{valid}' is not a range like '>= 1' or "
                                      f"'(0, 1]'") from None
                if not ok:
                    raise ConfigError(f"{where}: the default {default} is outside {valid}")
            elif not isinstance(valid, tuple) or default not in valid:
                raise ConfigError(f"{where}: the valid set must be a tuple holding the default")


def display_name(algo: str) -> str:
    """The paper's name of a built-in; a plug-in's DISPLAY_NAME (default: its class name)."""
    if algo in DISPLAY_NAMES:
        return DISPLAY_NAMES[algo]
    cls = agent_class(algo)
    return getattr(cls, "DISPLAY_NAME", None) or cls.__name__


# ------------------------------------------------------------- the built-ins' tables, cached
# A built-in's HYPERPARAMS live in its module, and importing that imports torch (about 2 s a
# process). The workflow's plan reads them at every snakemake start, and the table scripts in
# their jobs, though neither trains. So the tables of all built-ins are cached as JSON in
# algorithms/__pycache__, keyed by a hash of this package's sources: an edited algorithm file
# changes the key, and the next reader imports the classes again. A module already imported
# is read live (a test's monkeypatch, a plug-in subclass).
PACKAGE = Path(__file__).resolve().parent
_TABLES: dict = {}


def _tables_cache_file() -> Path:
    digest = hashlib.sha256()
    for path in sorted(PACKAGE.glob("*.py")):
        digest.update(path.name.encode() + b"\0" + path.read_bytes())
    return PACKAGE / "__pycache__" / f"builtin_tables.{digest.hexdigest()[:20]}.json"


def _live_tables(algo):
    cls = agent_class(algo)
    return cls.HYPERPARAMS, dict(getattr(cls, "FORMER_DEFAULTS", None) or {})


def _decoded(table: dict) -> dict:
    """JSON's lists back to the registry's tuples: (default, doc[, range or a set's tuple])."""
    return {key: tuple(tuple(x) if isinstance(x, list) else x for x in entry)
            for key, entry in table.items()}


def _cached_tables() -> dict:
    from algorithms.io import write_text_atomic

    path = _tables_cache_file()
    try:
        data = json.loads(path.read_text())
        return {a: (_decoded(t["HYPERPARAMS"]), t["FORMER_DEFAULTS"]) for a, t in data.items()}
    except (OSError, ValueError, KeyError, TypeError, AttributeError):
        pass  # absent, stale or damaged: read the classes and write it anew
    tables = {a: _live_tables(a) for a in ALGORITHMS}
    text = json.dumps({a: {"HYPERPARAMS": h, "FORMER_DEFAULTS": f}
                       for a, (h, f) in tables.items()})  # in the classes' order: docs follow it
    try:
        for old in path.parent.glob("builtin_tables.*.json"):
            old.unlink(missing_ok=True)
        write_text_atomic(path, text)
    except OSError:
        pass  # a read-only checkout: the classes are read again in the next process
    return tables


def builtin_tables(algo: str) -> tuple[dict, dict]:
    """(HYPERPARAMS, FORMER_DEFAULTS) of a built-in algorithm."""
    if ALGORITHMS[algo].split(":")[0] in sys.modules:
        return _live_tables(algo)
    if not _TABLES:
        _TABLES.update(_cached_tables())
    return _TABLES[algo]


def _tables(algo: str) -> tuple[dict, dict]:
    """(HYPERPARAMS, FORMER_DEFAULTS) of a built-in or a plug-in."""
    return builtin_tables(algo) if algo in ALGORITHMS else _live_tables(algo)


def hyperparams(algo: str) -> dict:
    """The algorithm's own HYPERPARAMS {key: (default, doc[, allowed values])}."""
    return _tables(algo)[0]


def defaults(algo: str) -> dict:
    """{key: (default, doc[, allowed values])} of the algorithm and the training loop."""
    return {**hyperparams(algo), **LOOP_HYPERPARAMS}


def as_recorded(algo: str, hyperparams: dict) -> dict:
    """A run's recorded hyperparameters with the keys it lacks because it predates them, set
    to what it ran with: a key missing from an old run normally means the behaviour before the
    switch existed, which is the switch's default; where a default changed later, the class's
    FORMER_DEFAULTS {key: value} gives that older behaviour instead. Other missing keys stay
    missing (comparisons fill them with today's defaults)."""
    return {**_tables(algo)[1], **hyperparams}


# an integer key's values fit a 64-bit signed integer (torch, numpy and the JSON readers)
INT_LIMIT = 2**63
_NUMBER = r"[-+]?(?:inf|\d+(?:\.\d*)?(?:e[-+]?\d+)?)"
_BOUND = re.compile(rf"^(>=|>|<=|<)\s*({_NUMBER})$")
_INTERVAL = re.compile(rf"^([\[(])\s*({_NUMBER})\s*,\s*({_NUMBER})\s*([\])])$")


def in_range(value, spec: str) -> bool:
    """Whether a number satisfies a range spec: '>= 1', '> 0', '[0, 1)', '(0, 1]', ...
    A bound ('>= 1') is a range of finite numbers; infinity is in a range only where an
    interval closes on it ('(0, inf]': documented as a value of the key)."""
    if (m := _BOUND.match(spec)):
        bound = float(m.group(2))
        return math.isfinite(value) and {">=": value >= bound, ">": value > bound,
                                         "<=": value <= bound, "<": value < bound}[m.group(1)]
    if (m := _INTERVAL.match(spec)):
        lo, hi = float(m.group(2)), float(m.group(3))
        above = value >= lo if m.group(1) == "[" else value > lo
        below = value <= hi if m.group(4) == "]" else value < hi
        return above and below
    raise ValueError(f"not a range: {spec!r}")


def valid_values(entry):
    """The third field of a registry entry: a tuple of allowed values, a range spec, or None."""
    return entry[2] if len(entry) > 2 else None


def check_value(key, value, constraint):
    """ConfigError (one line: key, value, range) unless value lies in the constraint. The one
    range check of a hyperparameter (CLI, configs, plug-ins' tables): NaN never passes, and
    infinity only where the range names it."""
    if isinstance(value, bool):
        return
    if isinstance(value, float) and not math.isfinite(value) and not (
            isinstance(constraint, str) and in_range(value, constraint)):
        valid = "must be a finite number" if not isinstance(constraint, str) else (
            f"must be {constraint_text(constraint)}" + ("" if "inf" in constraint else ", finite"))
        raise ConfigError(f"bad value {value} for '{key}': {valid}")
    if constraint is None:
        return
    if isinstance(constraint, str):
        if isinstance(value, (int, float)) and not in_range(value, constraint):
            raise ConfigError(f"bad value {value} for '{key}': must be {constraint_text(constraint)}")
    elif value not in constraint:
        raise ConfigError(f"bad value '{value}' for '{key}'; allowed: "
                          f"{', '.join(map(str, constraint))}")


def constraint_text(constraint) -> str:
    """'>= 1', 'in [0, 1)', 'one of mse, kl': how a range reads in messages and tables."""
    if constraint is None:
        return ""
    if isinstance(constraint, str):
        return constraint if _BOUND.match(constraint) else f"in {constraint}"
    return "one of " + ", ".join(map(str, constraint))


def parse_value(key, text, default, allowed=None):
    """Convert a --set string to the default's type (ints accept 1e4, bools true/false)."""
    try:
        if isinstance(default, bool):
            if text.lower() not in ("true", "false", "1", "0"):
                raise ValueError
            value = text.lower() in ("true", "1")
        elif isinstance(default, int):
            number = float(text)  # inf, 1e400: not a whole number
            if not math.isfinite(number) or number != int(number):
                raise ValueError
            value = int(text) if text.lstrip("+-").isdigit() else int(number)
            if abs(value) >= INT_LIMIT:
                raise ValueError
        elif isinstance(default, float):
            value = float(text)
        else:
            value = text
    except ValueError:
        expected = type(default).__name__
        if expected == "int":
            expected += " (a whole number, finite, of magnitude below 2**63)"
        raise ConfigError(f"bad value '{text}' for '{key}': expected {expected}") from None
    if isinstance(value, float) and value != value:
        raise ConfigError(f"bad value '{text}' for '{key}': NaN")
    check_value(key, value, allowed)
    return value


def resolve(algo: str, overrides: dict) -> dict:
    """The run's hyperparameters: the registry defaults with overrides applied and checked.
    Override values may be strings (from the CLI) or already typed (from a config)."""
    table = defaults(algo)
    hp = {key: entry[0] for key, entry in table.items()}
    for key, value in overrides.items():
        if key not in table:
            raise ConfigError(f"unknown hyperparameter '{key}' for {algo}; valid: {', '.join(table)}")
        default, allowed = table[key][0], valid_values(table[key])
        text = str(value).lower() if isinstance(value, bool) else str(value)
        hp[key] = parse_value(key, text, default, allowed)
    return hp
