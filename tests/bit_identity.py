"""Bit-identity of results across a refactor: a fixed baseline, taken at one commit before the
first move, and a check that the code today still computes exactly the same (issue 28).

    python tests/bit_identity.py --check            # retrain the cases below, compare
    python tests/bit_identity.py --check-smoke DIR  # DIR/tables/*.csv of a smoke run (SMOKE_COMMAND)
    python tests/bit_identity.py --write            # record a new baseline (a deliberate change)
    python tests/bit_identity.py --write-smoke DIR

Training: the eight built-in algorithms, three more NNPG searches (the IRA anchors with their
k-nearest kernel, the eager search, several chunks) and the plug-in example, each with two seeds
as the two members of one process, on CPU with one thread, in a tiny budget. Per case and seed
the sha256 of eval.csv and of diagnostics.csv with the wall-clock columns removed (only eval.csv
has one, wall_s: algorithms/outputs.py). Settings that another issue changes on purpose are
stated here explicitly (cvae_q_z=prior), so such a change does not read as a mismatch.
Smoke: each CSV under a smoke workflow's tables/ (the workflow's tables, not its figures, whose
bytes carry a date), but the runtime tables and the columns that hold measured wall clock. The
baseline keeps the tables themselves (tests/bit_identity_smoke/, small), so that a check can say
what differs: a table is identical byte for byte, or its rows (matched by SMOKE_KEYS) and columns
hold the baseline's cells unchanged and every difference is one that SMOKE_CHANGES declares, with
the commit that made it on purpose; anything else is a mismatch, and so is a declaration that
matches no difference. A declared cell may hold any value: to pin the tables as they are after
the declared changes, take a new baseline from a run of that commit (--write-smoke; it records
SMOKE_COMMAND) and empty SMOKE_CHANGES. The run to compare states the baseline's cvae_q_z
default (tests/bit_identity_smoke.yaml, laid over config/smoke.yaml); a baseline with today's
defaults needs no overlay.
Not collected by pytest (no test_ prefix): minutes of CPU.
"""
import argparse
import csv
import hashlib
import io
import json
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # the plug-in example is imported as examples.td3_layernorm

BASELINE = Path(__file__).with_name("bit_identity.json")
TASK = "Hopper-v5"  # cheap: episodes of an untrained policy end within a few hundred steps
SEEDS = (0, 1)
TIME_COLUMNS = {"eval.csv": {"wall_s"}, "diagnostics.csv": set()}
TIME_TABLE = "_runtime.csv"  # {experiment}_runtime.csv: measured wall clock and memory
SMOKE_TIME_COLUMNS = {"ms_per_update"}  # the mechanism table's measured speed
SMOKE_BASELINE = Path(__file__).with_name("bit_identity_smoke")
SMOKE_COMMAND = ("snakemake all --cores 1 --configfile config/smoke.yaml "
                 "tests/bit_identity_smoke.yaml")
# the columns that name a row of each smoke table
SMOKE_KEYS = {"claims.csv": ("id",), "gym_results.csv": ("task", "step", "variant"),
              "gym_results_vs_paper.csv": ("task", "step", "variant"),
              "hyperparameters.csv": ("hyperparameter",), "qcvae_mechanism.csv": ("task", "variant"),
              "settings.csv": ("variant", "hyperparameter")}
# The smoke tables' differences from the baseline that other issues made on purpose, each with the
# commit that made it: {table: {"table": why, "columns": {column: why}, "rows": {row: why},
# "cells": {(row or "*" for every row, column): why}}}. Values not named here must be identical.
VERDICTS = "the verdicts issue #25, 73438bc"
_CLAIMS_COLUMNS = ("n", "method", "magnitude", "decision", "seeds_to_decide",
                   "core_hours_to_decide", "to_decide")
_T_INTERVAL = f"t intervals over seeds instead of the range ({VERDICTS})"
SMOKE_CHANGES = {
    "claims.csv": {
        "columns": {c: f"the interval's n and method, the cost of deciding ({VERDICTS})"
                    for c in _CLAIMS_COLUMNS},
        "rows": {"cvae_and_qcvae_above_td3": "a claim added (73438bc)"},
        "cells": {
            ("*", "rule"): f"Holm over a claim's parts ({VERDICTS})",
            ("*", "detail"): f"t intervals, n and p of each part, Holm ({VERDICTS}; 8bc7ada)",
            ("nnpg_fails", "at_step"): "read at the paper's 2M (tables/paper/claims.yaml, 73438bc)",
            ("nnpg_fails", "paper_step"): "the paper's 2M (tables/paper/claims.yaml, 73438bc)",
            ("mu1.5_slower_late", "statistic"): "a slope of the later half (73438bc)",
            ("dmc_ebp_ddpg_above_ddpg", "comparison"): "both pairs of the DMC claim (73438bc)",
            ("alpha_all_above_td3", "comparison"): "alpha = 0 (w/ CVAE) left out (73438bc)",
            ("noise_td3_halfcheetah_improves", "verdict"): f"the seed minimum named ({VERDICTS})",
            ("toy_value_closer", "verdict"): f"the seed minimum named ({VERDICTS})",
            ("toy_value_closer", "ci_low"): _T_INTERVAL,
            ("toy_value_closer", "ci_high"): _T_INTERVAL,
        },
    },
    "gym_results_vs_paper.csv": {
        "columns": {c: "Welch's test against the paper, Holm (the first-column issue #26, 73438bc)"
                    for c in ("welch_p", "holm_p", "differs")},
    },
    "hyperparameters.csv": {
        "cells": {
            **{("cvae_q_z", c): "the cvae_q_z default back to encoder (73438bc)"
               for c in ("description", "valid", "ebp_ddpg", "ebp")},
            **{("prior_z_clip", c): "one range check, written 'in (0, inf]' (73438bc)"
               for c in ("description", "valid")},
        },
    },
    "qcvae_mechanism.csv": {
        "cells": {("*", f"{q}_{side}"): _T_INTERVAL for side in ("low", "high")
                  for q in ("q_gap", "q_gap_late", "anchor_beats_actor", "final_return")},
    },
    "settings.csv": {"table": "the settings table added (the config issue #29, 73438bc)"},
}
BUDGET = {"steps": 600, "start_steps": 200, "eval_every": 300, "eval_episodes": 2,
          "diag_every": 100, "batch_size": 64, "hidden": 32, "checkpoint_every": 0}
EBP = {"cvae_hidden": 32, "cvae_q_z": "prior", "decay_every": 200}
CASES = {
    "ddpg": ("ddpg", {}),
    "td3": ("td3", {}),
    "sac": ("sac", {}),
    "bac": ("bac", {}),
    "alh": ("alh", {"memory_hidden": 32}),
    "nnpg": ("nnpg", {"decay_every": 200}),
    "nnpg-sampled": ("nnpg", {"decay_every": 200, "anchor_source": "sampled",
                              "anchor_warmup": 100, "nn_chunk": 256}),
    "nnpg-eager": ("nnpg", {"decay_every": 200, "nn_compile": False, "nn_chunk": 256}),
    "nnpg-sampled-eager": ("nnpg", {"anchor_source": "sampled", "anchor_warmup": 100,
                                    "nn_compile": False, "nn_chunk": 256}),
    "ebp_ddpg": ("ebp_ddpg", EBP),
    "ebp": ("ebp", EBP),
    "td3-ln": ("examples.td3_layernorm:TD3LayerNorm", {}),
}


def train_digests(names) -> dict:
    """{case: {seed: {file: sha256}}}, every case trained in a fresh temporary folder."""
    import torch

    from algorithms import registry
    from algorithms.train import train
    torch.set_num_threads(1)
    out = {}
    for name in names:
        algo, extra = CASES[name]
        hp = registry.resolve(algo, {**BUDGET, **extra})
        tick = time.perf_counter()
        with tempfile.TemporaryDirectory() as folder:
            train(algo, TASK, list(SEEDS), hp, folder, device="cpu", threads=1, progress=False,
                  handle_signals=False)
            out[name] = {str(s): {f: csv_digest(Path(folder) / f"seed{s}" / f, drop)
                                  for f, drop in TIME_COLUMNS.items()} for s in SEEDS}
        print(f"{name}: trained in {time.perf_counter() - tick:.0f} s", flush=True)
    return out


def smoke_tables(results: Path) -> dict:
    """{path relative to results: path} of the CSVs in the results folder's tables/ folders but
    the wall-clock ones."""
    files = sorted(p for p in results.rglob("*.csv") if "tables" in p.relative_to(results).parts
                   and not p.name.endswith(TIME_TABLE))
    if not files:
        sys.exit(f"error: no tables/*.csv under {results}: give the smoke workflow's results "
                 f"folder")
    return {str(p.relative_to(results)): p for p in files}


def read_table(path: Path, drop=SMOKE_TIME_COLUMNS) -> tuple:
    """(header, rows) of a CSV with the columns `drop` removed. A row whose number of fields is
    not the header's (a blank line too) raises ValueError: no column could be trusted."""
    with path.open(newline="") as handle:
        rows = list(csv.reader(handle))
    header = rows[0] if rows else []
    for line, row in enumerate(rows[1:], start=2):
        if len(row) != len(header):
            raise ValueError(f"{path.name}: line {line} has {len(row)} fields, its header "
                             f"{len(header)}")
    keep = [j for j, name in enumerate(header) if name not in drop]
    return [header[j] for j in keep], [[row[j] for j in keep] for row in rows[1:]]


def table_text(header: list, rows: list) -> str:
    """The table as csv writes it ("" for an empty file)."""
    if not header and not rows:
        return ""
    text = io.StringIO()
    csv.writer(text, lineterminator="\n").writerows([header, *rows])
    return text.getvalue()


def table_digest(header: list, rows: list) -> str:
    """sha256 of the table as table_text writes it."""
    return hashlib.sha256(table_text(header, rows).encode()).hexdigest()


def csv_digest(path: Path, drop=()) -> str:
    """sha256 of a CSV with the columns `drop` removed (rows re-written as csv writes them)."""
    return table_digest(*read_table(path, drop))


def compare_table(name: str, old: tuple, new: tuple, changes: dict) -> tuple:
    """(declared, mismatches): lines naming each difference between the baseline table `old` and
    the table `new` (both (header, rows)), split by whether `changes` (SMOKE_CHANGES[name])
    declares it. Rows are matched by SMOKE_KEYS[name]; the rows both have keep their order."""
    declared, bad, used = [], [], set()

    def note(is_declared, what):
        (declared if is_declared else bad).append(f"{name}: {what}")

    def declaration(kind, key):
        """The reason `changes` gives for this difference (None: undeclared); marks it used."""
        for k in (key, ("*", key[1])) if kind == "cells" else (key,):
            if k in changes.get(kind, {}):
                used.add((kind, k))
                return changes[kind][k]
        return None

    (old_header, old_rows), (new_header, new_rows) = old, new
    for column in new_header:
        if column not in old_header:
            why = declaration("columns", column)
            note(why, f"column {column} added" + (f" ({why})" if why else ""))
    for column in old_header:
        if column not in new_header:
            note(False, f"column {column} is gone")
    if ([c for c in old_header if c in new_header]
            != [c for c in new_header if c in old_header]):
        note(False, "the columns both tables have are in another order")
    key = SMOKE_KEYS.get(name, ())
    if not key or not set(key) <= set(old_header) & set(new_header):
        note(False, f"no key columns {key or '(none in SMOKE_KEYS)'} on both sides to match rows "
                    "by")
        return declared, bad

    def by_key(header, rows):
        at = [header.index(c) for c in key]
        keyed = {}
        for row in rows:
            keyed.setdefault("/".join(row[j] for j in at), []).append(dict(zip(header, row)))
        return keyed

    old_keyed, new_keyed = by_key(*old), by_key(*new)
    for row in {**old_keyed, **new_keyed}:
        if len(old_keyed.get(row, ())) > 1 or len(new_keyed.get(row, ())) > 1:
            note(False, f"row {row} is there more than once")
        elif row not in new_keyed:
            note(False, f"row {row} is gone")
        elif row not in old_keyed:
            why = declaration("rows", row)
            note(why, f"row {row} added" + (f" ({why})" if why else ""))
        else:
            for column in old_header:
                before, now = old_keyed[row][0][column], new_keyed[row][0].get(column)
                if column in new_header and before != now:
                    why = declaration("cells", (row, column))
                    note(why, f"row {row}, column {column}: {before!r} -> {now!r}"
                         + (f" ({why})" if why else ""))
    both = [row for row in old_keyed if row in new_keyed]
    if both != [row for row in new_keyed if row in old_keyed]:
        note(False, "the rows both tables have are in another order")
    for kind in ("columns", "rows", "cells"):
        for key in changes.get(kind, {}):
            if (kind, key) not in used:  # a declaration must match: it is not a blank cheque
                note(False, f"declared but not seen: {kind[:-1]} {key}")
    return declared, bad


def write_smoke(results: Path) -> dict:
    """Copy the smoke tables (time columns removed) into SMOKE_BASELINE; {name: sha256}."""
    digests = {}
    for name, path in smoke_tables(results).items():
        table = read_table(path)
        (SMOKE_BASELINE / name).parent.mkdir(parents=True, exist_ok=True)
        (SMOKE_BASELINE / name).write_text(table_text(*table))
        digests[name] = table_digest(*table)
    return digests


def check_smoke(results: Path, recorded: dict) -> int:
    """Compare a smoke run's tables with the baseline's; print the result; the mismatch count."""
    now = smoke_tables(results)
    identical = bad_count = 0
    for name in sorted(set(recorded) | set(now)):
        table = Path(name).name
        if name not in now:
            print(f"MISMATCH {name}: in the baseline, not made now")
            bad_count += 1
            continue
        if name not in recorded:
            why = SMOKE_CHANGES.get(table, {}).get("table")
            print(f"{'declared' if why else 'MISMATCH'} {name}: a table the baseline has not"
                  + (f" ({why})" if why else ""))
            bad_count += not why
            continue
        if not (SMOKE_BASELINE / name).is_file():
            sys.exit(f"error: {SMOKE_BASELINE.name}/{name}, the baseline's copy of the table, is "
                     f"missing; take the baseline again with --write-smoke")
        old = read_table(SMOKE_BASELINE / name)
        if table_digest(*old) != recorded[name]:
            sys.exit(f"error: {SMOKE_BASELINE.name}/{name} does not match its digest in "
                     f"{BASELINE.name}: the baseline was edited; take it again with --write-smoke")
        try:
            new = read_table(now[name])
        except ValueError as err:
            print(f"MISMATCH {name}: {err}")
            bad_count += 1
            continue
        changes = {k: v for k, v in SMOKE_CHANGES.get(table, {}).items() if k != "table"}
        if old == new and not changes:
            identical += 1
            print(f"identical {name}")
            continue
        if "table" in SMOKE_CHANGES.get(table, {}):
            print(f"MISMATCH {name}: declared as a new table, but the baseline has it")
            bad_count += 1
        declared, bad = compare_table(table, old, new, changes)
        for line in declared:
            print(f"declared {line}")
        for line in bad:
            print(f"MISMATCH {line}")
        bad_count += len(bad)
        if not bad:
            print(f"identical {name} but for the declared changes above")
    print(f"smoke tables: {identical} of {len(set(recorded) | set(now))} identical byte for byte, "
          f"{bad_count} undeclared difference(s)")
    return bad_count


def smoke_commit(results: Path) -> str:
    """The one commit that the results folder's runs record (run.json git_commit)."""
    commits = {json.loads(p.read_text()).get("git_commit") for p in results.rglob("run.json")}
    if len(commits) != 1:
        sys.exit(f"error: the runs under {results} record {len(commits)} commits "
                 f"({', '.join(map(str, sorted(commits, key=str)))}); a baseline needs one")
    return commits.pop()


def flatten(tree: dict, prefix="") -> dict:
    """{"a": {"b": x}} -> {"a/b": x}."""
    out = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            out.update(flatten(value, f"{prefix}{key}/"))
        else:
            out[prefix + key] = value
    return out


def compare(kind, recorded: dict, now: dict) -> int:
    """Print each mismatch (and what is only on one side); returns their number."""
    old, new = flatten(recorded), flatten(now)
    bad = 0
    for key in sorted(set(old) | set(new)):
        if old.get(key) != new.get(key):
            bad += 1
            print(f"MISMATCH {kind} {key}: baseline {old.get(key, 'absent')}, "
                  f"now {new.get(key, 'absent')}")
    total = len(set(old) | set(new))
    print(f"{kind}: {total - bad} of {total} digests identical")
    return bad


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--check", action="store_true", help="retrain and compare with the baseline")
    mode.add_argument("--write", action="store_true", help="retrain and record the baseline")
    mode.add_argument("--check-smoke", type=Path, metavar="RESULTS")
    mode.add_argument("--write-smoke", type=Path, metavar="RESULTS")
    parser.add_argument("--only", nargs="+", choices=list(CASES),
                        help="--check: train only these cases")
    args = parser.parse_args(argv)
    if args.only and not args.check:
        parser.error("--only goes with --check (a baseline records every case)")
    args.only = args.only or list(CASES)
    from algorithms.io import git_commit
    baseline = json.loads(BASELINE.read_text()) if BASELINE.is_file() else {}
    for folder in (args.check_smoke, args.write_smoke):
        if folder is not None and not folder.is_dir():
            sys.exit(f"error: {folder} is not a folder: give the smoke workflow's results folder")
    if args.check or args.check_smoke:
        key = "training" if args.check else "smoke_tables"
        if key not in baseline:
            sys.exit(f"error: {BASELINE.name} holds no '{key}' baseline; record one with "
                     + ("--write" if args.check else "--write-smoke RESULTS"))
        if args.check:
            missing = [n for n in args.only if n not in baseline[key]]
            if missing:
                sys.exit(f"error: no baseline for case(s) {', '.join(missing)}")
            recorded, now = {n: baseline[key][n] for n in args.only}, train_digests(args.only)
            commit = git_commit()
            print(f"baseline taken at {baseline[key + '_commit']}; now at {commit}")
            sys.exit(1 if compare(key, recorded, now) else 0)
        print(f"baseline taken at {baseline[key + '_commit']} ({baseline['smoke_command']}); "
              f"now at {smoke_commit(args.check_smoke)}, to be made by {SMOKE_COMMAND}")
        sys.exit(1 if check_smoke(args.check_smoke, baseline[key]) else 0)
    if args.write:
        baseline.update(training=train_digests(args.only), training_commit=git_commit(),
                        task=TASK, seeds=list(SEEDS), budget=BUDGET,
                        cases={n: list(c) for n, c in CASES.items()})
    else:
        baseline.update(smoke_tables=write_smoke(args.write_smoke),
                        smoke_tables_commit=smoke_commit(args.write_smoke),
                        smoke_command=SMOKE_COMMAND)
    BASELINE.write_text(json.dumps(baseline, indent=1, sort_keys=True) + "\n")
    print(f"wrote {BASELINE.relative_to(ROOT)}")


if __name__ == "__main__":
    main()
