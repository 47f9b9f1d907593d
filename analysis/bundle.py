"""Results that travel (docs/results.md): a results folder exported as one checked archive, and
runs taken from such bundles instead of being trained again.

A bundle is a zip archive:

    manifest.json                      schema, id, checksums, provenance (below)
    runs/<task>/<variant>/<budget>/[seeds../]seed<S>/{eval.csv, diagnostics.csv, run.json,
                                                       value_profile.csv}
    benchmarks/train/<task>/<variant>/<budget>/<group>.tsv   the train jobs' benchmark files
    tidy/<experiment>*.csv             the exporting machine's tidy tables
    config/<name>.yaml                 the config(s) the runs were made with

Checkpoints and logs are never included. The manifest lists the SHA-256 of every other file;
its `id` is the SHA-256 of that list, so two bundles with the same files have the same id.

A run's identity is (task, algorithm, resolved hyperparameters, seed): the budget is part of the
hyperparameters (steps, eval_every, start_steps, eval_episodes), the seed group of its process
is not, nor are the settings that cannot change a result (IDENTITY_EXCLUDED). `choose_sources`
decides, per planned run, whether it comes from the local results folder, from a bundle, or
is still to train; the workflow (workflow/rules/common.smk) calls it before any job runs.
"""
from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import math
import platform
import socket
import sys
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

from algorithms.io import git_commit, write_atomic

from .io import BUNDLE_SEP

SCHEMA = 1
MANIFEST = "manifest.json"
RUN_FILES = ("eval.csv", "diagnostics.csv", "run.json", "value_profile.csv")
REQUIRED_RUN_FILES = ("eval.csv", "diagnostics.csv", "run.json")
# settings that never change a run's results: checkpoints are bit-exact (docs/checkpoint.md)
IDENTITY_EXCLUDED = ("checkpoint_every", "keep_checkpoint")
BUDGET_KEYS = ("steps", "eval_every", "start_steps", "eval_episodes")
LICENCE = "MIT"
CITATION = ("The EBP reproduction suite contributors, EBP reproduction suite (MIT licence; "
            "CITATION.cff), reproducing G. Gao, W. Zhao, X. Liu and N. Jia, Expert Behavior "
            "Prior Reinforcement Learning (EBP)")


class BundleError(Exception):
    """A bundle that cannot be used; the message is one line naming the bundle and the fault."""


# ------------------------------------------------------------------------------ identities
def _canonical(value):
    """Numbers compared as numbers (1 == 1.0; inf as 'inf'), everything else as JSON has it."""
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, (int, float)):
        return "inf" if math.isinf(value) and value > 0 else (
            "-inf" if math.isinf(value) else float(value))
    return value


def _defaults(algo):
    from algorithms import registry
    try:
        return {k: v[0] for k, v in registry.defaults(algo).items()}
    except (registry.ConfigError, ImportError, AttributeError):
        return {}


def recorded_hyperparams(algo, hp) -> dict:
    """A run's recorded hyperparameters as it ran (registry.as_recorded: a key it predates
    whose default changed since takes the older value); a plug-in not importable here: as
    recorded."""
    from algorithms import registry
    try:
        return registry.as_recorded(algo, hp or {})
    except (registry.ConfigError, ImportError, AttributeError):
        return dict(hp or {})


def full_hyperparams(algo, hp) -> dict:
    """hp with every registry key the run lacks at its default (a switch added later, whose
    default is the old behaviour, does not make an older run another run), minus the keys of
    IDENTITY_EXCLUDED, numbers canonical."""
    merged = {**_defaults(algo), **(hp or {})}
    return {k: _canonical(v) for k, v in sorted(merged.items()) if k not in IDENTITY_EXCLUDED}


def run_identity(task, algo, hp, seed, without=()) -> str:
    """The identity of a run as one string (JSON); `without` drops keys (e.g. 'steps')."""
    hp = {k: v for k, v in full_hyperparams(algo, hp).items() if k not in without}
    return json.dumps({"task": task, "algo": algo, "seed": int(seed), "hyperparams": hp},
                      sort_keys=True)


def hyperparam_difference(algo, theirs: dict, ours: dict, ignore=BUDGET_KEYS):
    """The first hyperparameter (outside `ignore`) on which two runs' settings differ, as
    'key is X there, Y here', or None."""
    a, b = full_hyperparams(algo, theirs), full_hyperparams(algo, ours)
    for key in sorted(set(a) | set(b)):
        if key in ignore:
            continue
        if a.get(key, "<unset>") != b.get(key, "<unset>"):
            return f"'{key}' is {a.get(key, '<unset>')} there, {b.get(key, '<unset>')} here"
    return None


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def content_digest(file_shas: dict) -> str:
    """One digest of a run's files ({name: sha256}), the same for a local folder and a bundle."""
    lines = "".join(f"{name}:{file_shas[name]}\n" for name in sorted(file_shas))
    return sha256(lines.encode())


def local_content_digest(run_dir) -> str:
    shas = {}
    for name in RUN_FILES:
        path = Path(run_dir) / name
        if path.is_file():
            shas[name] = sha256(path.read_bytes())
    return content_digest(shas)


# ---------------------------------------------------------------------------------- export
def _run_parts(rel: Path):
    """(task, variant, budget tag, group folder) of runs/<task>/<variant>/<tag>/[group/]seedS."""
    parts = rel.parts
    if len(parts) not in (5, 6) or parts[0] != "runs" or not parts[-1].startswith("seed"):
        return None
    group = parts[4] if len(parts) == 6 else parts[-1]
    return parts[1], parts[2], parts[3], group


def find_runs(results, variants=None, tasks=None, run_dirs=None, seeds=None) -> list[Path]:
    """The seed folders (holding run.json) under results/runs, relative to results, filtered by
    variant and task names and seeds, or exactly `run_dirs` (paths under results) when given."""
    results = Path(results)
    if run_dirs is not None:
        found = sorted({Path(d).resolve().relative_to(results.resolve()) for d in run_dirs
                        if (Path(d) / "run.json").is_file()})
    else:
        found = sorted(p.parent.relative_to(results)
                       for p in (results / "runs").glob("**/seed*/run.json"))
    out = []
    for rel in found:
        parts = _run_parts(rel)
        if parts is None:
            continue
        if variants and parts[1] not in variants:
            continue
        if tasks and parts[0] not in tasks:
            continue
        if seeds is not None and int(rel.name.removeprefix("seed")) not in set(seeds):
            continue
        out.append(rel)
    return out


def export_bundle(results, out, configs=(), variants=None, tasks=None, run_dirs=None,
                  experiments=None, licence=LICENCE, seeds=None) -> dict:
    """Write one bundle of a results folder to `out` (atomically) and return its manifest.
    configs: config files to include; experiments: the tidy tables to include (all when None).
    Raises BundleError when there is nothing to export."""
    results = Path(results)
    runs = find_runs(results, variants, tasks, run_dirs, seeds)
    if not runs:
        raise BundleError(f"{results}: no finished or unfinished run (seed folder with run.json) "
                          "matches; nothing to export")
    files = {}        # member name -> bytes
    entries = []
    versions = set()  # the runs' package versions, each as canonical JSON
    for rel in runs:
        task, variant, tag, group = _run_parts(rel)
        shas = {}
        for name in RUN_FILES:
            path = results / rel / name
            if path.is_file():
                data = path.read_bytes()
                files[f"{rel.as_posix()}/{name}"] = data
                shas[name] = sha256(data)
        run = json.loads(files[f"{rel.as_posix()}/run.json"])
        versions.add(json.dumps(run.get("versions", {}), sort_keys=True))
        bench = f"benchmarks/train/{task}/{variant}/{tag}/{group}.tsv"
        if (results / bench).is_file():
            files.setdefault(bench, (results / bench).read_bytes())
        else:
            bench = None
        entries.append({"dir": rel.as_posix(), "task": task, "variant": variant, "budget": tag,
                        "seed": run.get("seed"), "algo": run.get("algo"),
                        "status": run.get("status"), "steps_done": run.get("steps_done"),
                        "commit": run.get("git_commit"), "content": content_digest(shas),
                        "benchmark": bench})
    for path in sorted((results / "tidy").glob("*.csv")):
        if experiments is None or any(path.stem == e or path.stem.startswith(f"{e}_")
                                      for e in experiments):
            files[f"tidy/{path.name}"] = path.read_bytes()
    for cfg in configs:
        files[f"config/{Path(cfg).name}"] = Path(cfg).read_bytes()
    checksums = {name: sha256(data) for name, data in sorted(files.items())}
    manifest = {
        "schema": SCHEMA,
        "id": manifest_id(checksums),
        "created": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
        "host": socket.gethostname(),
        "platform": platform.platform(),
        "exported_from": str(results),
        "exported_by_commit": git_commit() or "unknown",
        "licence": licence,
        "citation": CITATION,
        "filter": {"variants": sorted(variants or []), "tasks": sorted(tasks or []),
                   "experiments": sorted(experiments or []),
                   "seeds": sorted(seeds) if seeds is not None else []},
        "commits": sorted({str(e["commit"]) for e in entries}),
        "versions": [json.loads(v) for v in sorted(versions)],
        "runs": entries,
        "files": checksums,
    }

    def write(f):
        with zipfile.ZipFile(f, "w", compression=zipfile.ZIP_DEFLATED) as z:
            for name, data in sorted(files.items()):
                z.writestr(_member_info(name), data)
            z.writestr(_member_info(MANIFEST), json.dumps(manifest, indent=1, sort_keys=True))
    write_atomic(out, write, mode="wb")
    return manifest


def _member_info(name):
    # a fixed timestamp: the same files give the same archive bytes
    info = zipfile.ZipInfo(name, date_time=(2020, 1, 1, 0, 0, 0))
    info.compress_type = zipfile.ZIP_DEFLATED
    info.external_attr = 0o644 << 16
    return info


def manifest_id(checksums: dict) -> str:
    return sha256("".join(f"{checksums[n]}  {n}\n" for n in sorted(checksums)).encode())


# ---------------------------------------------------------------------------------- import
@dataclass
class BundleRun:
    bundle: "Bundle"
    dir: str                       # member folder, runs/.../seedS
    task: str
    variant: str
    seed: int
    algo: str
    hyperparams: dict
    status: str
    content: str
    benchmark: str | None

    @property
    def location(self) -> str:
        """The run's folder as the analysis reads it (analysis.io: bundle!/member)."""
        return f"{self.bundle.path}{BUNDLE_SEP}{self.dir}"

    @property
    def benchmark_location(self) -> str | None:
        return None if self.benchmark is None else f"{self.bundle.path}{BUNDLE_SEP}{self.benchmark}"

    def describe(self) -> str:
        return f"{self.task}/{self.variant} seed {self.seed} ({self.dir})"


@dataclass
class Bundle:
    path: str
    manifest: dict
    runs: list = field(default_factory=list)

    @property
    def id(self) -> str:
        return self.manifest["id"]

    @property
    def name(self) -> str:
        return f"bundle {Path(self.path).name} ({self.id[:12]})"


def open_bundle(path) -> Bundle:
    """Read and check a bundle: a zip archive, a known schema, every file listed and none
    extra, every checksum right, every run complete. Raises BundleError (one line)."""
    path = str(Path(path).resolve())
    where = f"bundle {path}"
    if not Path(path).is_file():
        raise BundleError(f"{where}: file not found")
    try:
        with zipfile.ZipFile(path) as z:
            names = set(z.namelist())
            if MANIFEST not in names:
                raise BundleError(f"{where}: no {MANIFEST} (not a bundle of this suite)")
            try:
                manifest = json.loads(z.read(MANIFEST))
            except (json.JSONDecodeError, UnicodeDecodeError) as err:
                raise BundleError(f"{where}: {MANIFEST} is not valid JSON ({err})") from None
            if not isinstance(manifest, dict) or "schema" not in manifest:
                raise BundleError(f"{where}: {MANIFEST} has no schema version")
            if manifest["schema"] != SCHEMA:
                raise BundleError(f"{where}: unknown bundle schema version {manifest['schema']!r}"
                                  f" (this suite reads schema {SCHEMA})")
            for key in ("id", "files", "runs"):
                if key not in manifest:
                    raise BundleError(f"{where}: {MANIFEST} lacks '{key}'")
            listed = manifest["files"]
            missing = sorted(set(listed) - names)
            if missing:
                raise BundleError(f"{where}: {missing[0]} is listed in the manifest but missing "
                                  f"({len(missing)} file(s) missing)")
            extra = sorted(names - set(listed) - {MANIFEST})
            if extra:
                raise BundleError(f"{where}: {extra[0]} is not in the manifest "
                                  f"({len(extra)} extra file(s))")
            for name in sorted(listed):
                try:
                    data = z.read(name)
                except (zipfile.BadZipFile, OSError, EOFError) as err:
                    raise BundleError(f"{where}: {name} cannot be read ({err})") from None
                if sha256(data) != listed[name]:
                    raise BundleError(f"{where}: checksum mismatch for {name} (the file was "
                                      "changed after export)")
            if manifest_id(listed) != manifest["id"]:
                raise BundleError(f"{where}: the manifest id does not match its file list")
            bundle = Bundle(path, manifest)
            for entry in manifest["runs"]:
                bundle.runs.append(_bundle_run(bundle, z, entry, where))
    except zipfile.BadZipFile as err:
        raise BundleError(f"{where}: not a readable zip archive ({err}; truncated?)") from None
    return bundle


def _bundle_run(bundle, z, entry, where) -> BundleRun:
    folder = entry.get("dir", "")
    for name in REQUIRED_RUN_FILES:
        if f"{folder}/{name}" not in bundle.manifest["files"]:
            raise BundleError(f"{where}: run {folder} lacks {name}")
    run = json.loads(z.read(f"{folder}/run.json"))
    parts = _run_parts(Path(folder))
    if parts is None:
        raise BundleError(f"{where}: run folder {folder!r} is not runs/<task>/<variant>/...")
    shas = {n: bundle.manifest["files"][f"{folder}/{n}"] for n in RUN_FILES
            if f"{folder}/{n}" in bundle.manifest["files"]}
    algo = str(run.get("algo"))
    return BundleRun(bundle, folder, str(run.get("task", parts[0])), parts[1],
                     int(run.get("seed", -1)), algo,
                     recorded_hyperparams(algo, run.get("hyperparams")), str(run.get("status")),
                     content_digest(shas), entry.get("benchmark"))


# ----------------------------------------------------------------------- choosing sources
@dataclass
class PlannedRun:
    """A run the config asks for: its key in the plan, its local folder, what it must be."""
    key: tuple
    local_dir: str
    task: str
    variant: str
    algo: str
    hyperparams: dict    # resolved, budget included (partial: only the keys the config states)
    seed: int
    partial: bool = False  # a plug-in not installed here: match the stated keys only


@dataclass
class Source:
    kind: str                      # "local" or "bundle"
    run: BundleRun | None = None
    max_step: int | None = None    # a longer run cut at the planned budget

    @property
    def label(self) -> str:
        return "local" if self.kind == "local" else f"bundle:{self.run.bundle.id[:12]}"


LOCAL_TERMINAL = ("finished", "diverged")


def _local_run(planned: PlannedRun):
    """The local folder as a source when it holds a run that ended (finished or diverged)."""
    path = Path(planned.local_dir) / "run.json"
    if not path.is_file():
        return None
    try:
        status = json.loads(path.read_text()).get("status")
    except (OSError, json.JSONDecodeError, AttributeError):
        return None
    return "local" if status in LOCAL_TERMINAL else None


def check_variants(bundles, variants: dict):
    """A bundle run filed under a variant name this config defines must have that variant's
    hyperparameters. variants: {name: (algo, resolved hyperparameters)}. Raises BundleError."""
    for bundle in bundles:
        for run in bundle.runs:
            if run.variant not in variants:
                continue
            algo, hp = variants[run.variant]
            if run.algo != algo:
                raise BundleError(f"{bundle.name}: run {run.describe()} is algorithm {run.algo}, "
                                  f"but this config's variant '{run.variant}' is {algo}")
            diff = hyperparam_difference(algo, run.hyperparams, hp)
            if diff:
                raise BundleError(f"{bundle.name}: run {run.describe()} contradicts this config's "
                                  f"variant '{run.variant}': {diff}")


def choose_sources(planned, bundles, prefer=(), longer_budgets=False) -> dict:
    """{planned key: Source} for every planned run some source holds (the others train).

    Candidates: the local folder when its run ended, and every bundle run of the same identity
    (with longer_budgets and no exact one: the bundle runs identical but for a larger `steps`,
    the shortest of them, cut at the planned budget). One candidate, or several with identical content: used (local first).
    Different content: the first source named in `prefer` ('local' or a bundle's path) among
    the candidates wins; none named: BundleError naming the run and two of its sources."""
    exact, longer, by_run = {}, {}, {}
    for bundle in bundles:
        for run in bundle.runs:
            by_run.setdefault((run.task, run.algo, run.seed), []).append(run)
            exact.setdefault(run_identity(run.task, run.algo, run.hyperparams, run.seed),
                             []).append(run)
            if longer_budgets:
                longer.setdefault(run_identity(run.task, run.algo, run.hyperparams, run.seed,
                                               without=("steps",)), []).append(run)
    ranks = {}
    for i, name in enumerate(prefer):
        ranks["local" if name == "local" else str(Path(name).resolve())] = i
    out = {}
    for p in planned:
        steps = int(p.hyperparams.get("steps", 0))
        cands = []
        if _local_run(p):
            cands.append((Source("local"), local_content_digest(p.local_dir), "local"))
        if p.partial:
            held = [r for r in by_run.get((p.task, p.algo, p.seed), [])
                    if _states_match(p.hyperparams, r.hyperparams)]
        else:
            held = exact.get(run_identity(p.task, p.algo, p.hyperparams, p.seed), [])
        for run in held:
            cands.append((Source("bundle", run), run.content, run.bundle.path))
        if longer_budgets and not held:  # the shortest of the longer runs, cut at steps
            runs = [r for r in longer.get(run_identity(p.task, p.algo, p.hyperparams, p.seed,
                                                       without=("steps",)), [])
                    if int(r.hyperparams.get("steps", 0)) > steps]
            shortest = min((int(r.hyperparams["steps"]) for r in runs), default=None)
            for run in runs:
                if int(run.hyperparams["steps"]) == shortest:
                    cands.append((Source("bundle", run, max_step=steps),
                                  f"{run.content}@{steps}", run.bundle.path))
        if not cands:
            continue
        contents = {c[1] for c in cands}
        if len(contents) == 1:
            out[p.key] = cands[0][0]
            continue
        ranked = sorted((ranks[c[2]], i) for i, c in enumerate(cands) if c[2] in ranks)
        if ranked:
            out[p.key] = cands[ranked[0][1]][0]
            continue
        first = cands[0]
        other = next(c for c in cands if c[1] != first[1])
        raise BundleError(
            f"run {p.task}/{p.variant} seed {p.seed} differs between {_where(first)} and "
            f"{_where(other)}; name the source that wins in import_prefer (e.g. "
            f"import_prefer: [{_prefer_name(first)}])")
    return out


def _states_match(stated: dict, hp: dict) -> bool:
    """Every key the config states has the run's value (a plug-in whose defaults are unknown
    here; the loop's own defaults fill what the run lacks)."""
    from algorithms.registry import LOOP_HYPERPARAMS

    full = {**{k: v[0] for k, v in LOOP_HYPERPARAMS.items()}, **hp}
    return all(k in full and _canonical(full[k]) == _canonical(v) for k, v in stated.items()
               if k not in IDENTITY_EXCLUDED)


def _where(cand) -> str:
    source = cand[0]
    return "the local results folder" if source.kind == "local" else \
        f"{source.run.bundle.name} ({source.run.dir})"


def _prefer_name(cand) -> str:
    return "local" if cand[0].kind == "local" else cand[0].run.bundle.path


# -------------------------------------------------------------------------------------- CLI
def _cli(argv=None):
    parser = argparse.ArgumentParser(
        prog="python -m analysis.bundle",
        description="Export a results folder as one checked bundle, or check / list a bundle "
                    "(docs/results.md).")
    sub = parser.add_subparsers(dest="command", required=True)
    ex = sub.add_parser("export", help="RESULTS OUT.zip: every run (or a filtered part)")
    ex.add_argument("results")
    ex.add_argument("out")
    ex.add_argument("--variants", nargs="+")
    ex.add_argument("--tasks", nargs="+")
    ex.add_argument("--seeds", nargs="+", type=int)
    ex.add_argument("--experiments", nargs="+", help="tidy tables of these experiments only")
    ex.add_argument("--config", nargs="+", default=[], help="config file(s) the runs were made with")
    ex.add_argument("--licence", default=LICENCE)
    ex.add_argument("--overwrite", action="store_true",
                    help="replace OUT if it exists (default: refuse; a bundle may be all that is "
                         "left of its runs)")
    for name in ("verify", "list"):
        sub.add_parser(name, help=f"{name} BUNDLE.zip").add_argument("bundle")
    args = parser.parse_args(argv)
    try:
        if args.command == "export":
            for cfg in args.config:
                if not Path(cfg).is_file():
                    raise BundleError(f"config file {cfg} not found")
            if not Path(args.results).is_dir():
                raise BundleError(f"results folder {args.results} not found")
            if Path(args.out).exists() and not args.overwrite:
                raise BundleError(f"{args.out} exists; pass --overwrite to replace it")
            m = export_bundle(args.results, args.out, args.config, args.variants, args.tasks,
                              experiments=args.experiments, licence=args.licence,
                              seeds=args.seeds)
            print(f"{args.out}: {len(m['runs'])} runs, {len(m['files'])} files, id {m['id'][:12]}")
        else:
            b = open_bundle(args.bundle)
            if args.command == "verify":
                print(f"{b.name}: OK, {len(b.runs)} runs, {len(b.manifest['files'])} files, "
                      f"made {b.manifest.get('created')} on {b.manifest.get('host')}")
            else:
                for run in b.runs:
                    print(f"{run.dir}\t{run.algo}\t{run.status}")
    except (BundleError, OSError) as err:
        sys.exit(f"error: {err}")


if __name__ == "__main__":
    _cli()
