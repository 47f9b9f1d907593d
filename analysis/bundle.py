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
is still to train; the workflow (workflow/plan.py) calls it before any job runs.
"""
from __future__ import annotations

import argparse
import datetime
import hashlib
import json
import math
import platform
import re
import socket
import struct
import sys
import zipfile
import zlib
from dataclasses import dataclass, field, fields
from pathlib import Path

from algorithms import run_identity as run_identity_module
from algorithms.io import git_commit, write_atomic
from algorithms.stages import recorded_state

from .io import BUNDLE_SEP

SCHEMA = 1
MANIFEST = "manifest.json"
RUN_FILES = ("eval.csv", "diagnostics.csv", "run.json", "value_profile.csv")
REQUIRED_RUN_FILES = ("eval.csv", "diagnostics.csv", "run.json")
LICENCE = "MIT"
CITATION = ("The EBP reproduction suite contributors, EBP reproduction suite (MIT licence; "
            "CITATION.cff), reproducing G. Gao, W. Zhao, X. Liu and N. Jia, Expert Behavior "
            "Prior Reinforcement Learning (EBP)")


class BundleError(Exception):
    """A bundle that cannot be used; the message is one line naming the bundle and the fault."""


@dataclass(frozen=True)
class Limits:
    """What reading one bundle may cost (docs/results.md, "Limits"): a bundle is a file from
    someone else, so every member is checked against these caps from its header before it is
    read, and while it is read. Sizes in MB of 2**20 bytes, uncompressed. The defaults hold the
    paper grid's bundle (2380 runs at 2M steps: about 2.6 GB in all, its largest member, the
    gym experiment's tidy diagnostics, about 0.33 GB, its manifest about 3.3 MB) five times over
    or more, and stop a zip bomb (deflate reaches about 1000:1) before it is inflated."""
    member_mb: float = 2048     # one member, uncompressed
    total_mb: float = 16384     # all members together, uncompressed
    ratio: float = 100          # uncompressed / compressed size of a member above 1 MB
    json_mb: float = 32         # the manifest and each run.json, parsed in memory

    def check(self, where="bundle limits"):
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) \
                    or not math.isfinite(value) or value <= 0:
                raise BundleError(f"{where}: {f.name} must be a finite number > 0, not {value!r}")
        return self


MB = 2**20
RATIO_FLOOR = MB  # smaller members are not ratio-checked: tiny files compress oddly, cost nothing
CHUNK = MB        # members are hashed in pieces of this size, never held whole
# what a damaged archive or member makes zipfile and zlib raise
ZIP_FAULTS = (zipfile.BadZipFile, zipfile.LargeZipFile, zlib.error, OSError, EOFError,
              struct.error, ValueError, NotImplementedError, RuntimeError, OverflowError,
              KeyError, IndexError)
SHA256 = re.compile(r"^[0-9a-f]{64}$")


# ------------------------------------------------------------------------------ identities
# one run identity for the whole suite (algorithms/run_identity.py)
_canonical = run_identity_module.canonical
IDENTITY_EXCLUDED = run_identity_module.NOT_IDENTITY
BUDGET_KEYS = run_identity_module.BUDGET_KEYS
recorded_hyperparams = run_identity_module.as_ran
full_hyperparams = run_identity_module.full_settings
run_identity = run_identity_module.identity


def hyperparam_difference(algo, theirs: dict, ours: dict, ignore=BUDGET_KEYS):
    """The first setting (outside `ignore`) on which a recorded run (theirs, as it ran) and
    ours differ, as 'key is X there, Y here', or None."""
    return run_identity_module.describe(
        run_identity_module.first_difference(algo, theirs, ours, ignore))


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


def _whole(value) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def parse_run_json(data: bytes, where: str) -> dict:
    """A run.json as the bundle code uses it, or BundleError (one line, `where` names the file):
    an object; algo a string; seed a whole number >= 0; hyperparams an object of plain values
    (its budget keys whole numbers); task and status strings when present."""
    try:
        run = json.loads(data)
    except (ValueError, RecursionError) as err:  # ValueError: JSON, UTF-8, int digits
        raise BundleError(f"{where}: not valid JSON ({_fault(err)})") from None
    if not isinstance(run, dict):
        raise BundleError(f"{where}: top level is {type(run).__name__}, expected an object")
    if not isinstance(run.get("algo"), str):
        raise BundleError(f"{where}: 'algo' is {run.get('algo')!r:.60}, expected a string")
    if not _whole(run.get("seed")) or not 0 <= run["seed"] < 2**32:
        raise BundleError(f"{where}: 'seed' is {run.get('seed')!r:.60}, expected a whole number in "
                          "[0, 2**32)")
    hp = run.get("hyperparams", {})
    if not isinstance(hp, dict):
        raise BundleError(f"{where}: 'hyperparams' is {hp!r:.60}, expected an object")
    for key, value in hp.items():
        if not isinstance(value, (str, int, float, bool)) and value is not None:
            raise BundleError(f"{where}: hyperparams '{_shown(key)[:60]}' is {value!r:.60}, "
                              "expected a number, string, boolean or null")
        if key in BUDGET_KEYS and not _whole(value):
            raise BundleError(f"{where}: hyperparams '{_shown(key)[:60]}' is {value!r:.60}, "
                              "expected a whole number")
    for key in ("task", "status"):
        if key in run and not isinstance(run[key], str):
            raise BundleError(f"{where}: '{key}' is {run[key]!r:.60}, expected a string")
    return run


def first_duplicate(runs):
    """The first two folders of `runs` [(folder, task, algo, hyperparams, seed)] holding the
    same run (run_identity), or None: a bundle holds each run once."""
    seen = {}
    for folder, task, algo, hp, seed in runs:
        other = seen.setdefault(run_identity(task, algo, hp, seed), folder)
        if other != folder:
            return other, folder
    return None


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
    identities = []   # (folder, task, algo, hyperparams, seed) per run
    for rel in runs:
        task, variant, tag, group = _run_parts(rel)
        shas = {}
        for name in RUN_FILES:
            path = results / rel / name
            if path.is_file():
                data = path.read_bytes()
                files[f"{rel.as_posix()}/{name}"] = data
                shas[name] = sha256(data)
        run = parse_run_json(files[f"{rel.as_posix()}/run.json"], str(results / rel / "run.json"))
        identities.append((rel.as_posix(), run.get("task", task), run["algo"],
                           recorded_hyperparams(run["algo"], run.get("hyperparams")),
                           run["seed"]))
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
    twice = first_duplicate(identities)
    if twice:
        raise BundleError(f"{results}: {twice[0]} and {twice[1]} hold the same run (task, "
                          "algorithm, hyperparameters, seed); a bundle holds each run once: "
                          "export one of them (filter with --variants / --tasks / --seeds, or "
                          "move the other folder away)")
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


def open_bundle(path, limits: Limits = Limits(), expected_id: str | None = None) -> Bundle:
    """Read and check a bundle: a zip archive within `limits`, a known schema, a well-formed
    manifest (its id the pinned `expected_id` when given), every file listed and none extra,
    every checksum right, every run complete, well-formed and held once. Members are read in
    pieces, never whole, except the manifest and run.json files (limits.json_mb). Raises
    BundleError (one line naming the bundle, the member and the fault); writes nothing."""
    path = str(Path(path).resolve())
    where = f"bundle {path}"
    if not Path(path).is_file():
        raise BundleError(f"{where}: file not found")
    try:
        with zipfile.ZipFile(path) as z:
            infos = _checked_members(z, where, limits)
            if MANIFEST not in infos:
                raise BundleError(f"{where}: no {MANIFEST} (not a bundle of this suite)")
            manifest = _manifest(_read_json_member(z, infos[MANIFEST], where, limits), where)
            if expected_id is not None and manifest["id"] != expected_id:
                raise BundleError(f"{where}: its id is {manifest['id']}, not the pinned "
                                  f"{expected_id} (another bundle, or this one changed)")
            listed = manifest["files"]
            missing = sorted(set(listed) - set(infos))
            if missing:
                raise BundleError(f"{where}: {_shown(missing[0])} is listed in the manifest but "
                                  f"missing ({len(missing)} file(s) missing)")
            extra = sorted(set(infos) - set(listed) - {MANIFEST})
            if extra:
                raise BundleError(f"{where}: {_shown(extra[0])} is not in the manifest "
                                  f"({len(extra)} extra file(s))")
            run_jsons = {}
            for name in sorted(listed):
                if name.endswith("/run.json"):
                    run_jsons[name] = data = _read_json_member(z, infos[name], where, limits)
                    digest = sha256(data)
                else:
                    digest = _member_sha256(z, infos[name], where)
                if digest != listed[name]:
                    raise BundleError(f"{where}: checksum mismatch for {_shown(name)} (the file "
                                      "was changed after export)")
            if manifest_id(listed) != manifest["id"]:
                raise BundleError(f"{where}: the manifest id does not match its file list")
    except ZIP_FAULTS as err:
        raise BundleError(f"{where}: not a readable zip archive ({_fault(err)}; truncated?)") \
            from None
    bundle = Bundle(path, manifest)
    for entry in manifest["runs"]:
        bundle.runs.append(_bundle_run(bundle, entry, run_jsons, where))
    folders = [r.dir for r in bundle.runs]
    if len(set(folders)) != len(folders):
        twice = next(f for f in folders if folders.count(f) > 1)
        raise BundleError(f"{where}: {MANIFEST} lists run {_shown(twice)} twice")
    twice = first_duplicate((r.dir, r.task, r.algo, r.hyperparams, r.seed) for r in bundle.runs)
    if twice:
        raise BundleError(f"{where}: runs {twice[0]} and {twice[1]} are the same run (task, "
                          "algorithm, hyperparameters, seed); a bundle holds each run once")
    return bundle


def _fault(err) -> str:
    """An exception as a short phrase on one line."""
    text = " ".join(str(err).split()) or type(err).__name__
    return text[:200]


def _shown(name) -> str:
    """A member name from the archive as it can stand in a one-line message."""
    return name if name.isprintable() and len(name) <= 300 else repr(name)[:300]


def _checked_members(z, where, limits) -> dict:
    """{name: ZipInfo} once every member's header is within `limits` (before anything is
    inflated): each name once, no encryption, stored or deflated, sizes and ratio capped."""
    infos, total = {}, 0
    for info in z.infolist():
        name = info.filename
        shown = _shown(name)
        if name in infos:
            raise BundleError(f"{where}: member {shown} appears twice in the archive")
        infos[name] = info
        if info.flag_bits & 0x1:
            raise BundleError(f"{where}: member {shown} is encrypted (a bundle never is)")
        if info.compress_type not in (zipfile.ZIP_STORED, zipfile.ZIP_DEFLATED):
            raise BundleError(f"{where}: member {shown} uses compression method "
                              f"{info.compress_type}; bundles use deflate (8) or none (0)")
        if info.file_size > limits.member_mb * MB:
            raise BundleError(f"{where}: member {shown} is {info.file_size} bytes uncompressed, "
                              f"above the cap of {limits.member_mb:g} MB per member "
                              "(import_limits.member_mb, --max-member-mb)")
        if info.file_size > RATIO_FLOOR and info.file_size > limits.ratio * max(
                info.compress_size, 1):
            raise BundleError(f"{where}: member {shown} inflates {info.compress_size} bytes to "
                              f"{info.file_size}, above the cap of {limits.ratio:g}:1 "
                              "(import_limits.ratio, --max-ratio)")
        total += info.file_size
        if total > limits.total_mb * MB:
            raise BundleError(f"{where}: the members up to {shown} are {total} bytes "
                              f"uncompressed, above the cap of {limits.total_mb:g} MB per bundle "
                              "(import_limits.total_mb, --max-total-mb)")
    return infos


def _member_pieces(z, info, where):
    """A member's bytes in pieces of CHUNK, checked against its header's size as they come."""
    done, shown = 0, _shown(info.filename)
    try:
        with z.open(info) as f:
            while piece := f.read(CHUNK):
                done += len(piece)
                if done > info.file_size:
                    raise BundleError(f"{where}: member {shown} holds more than its "
                                      f"header's {info.file_size} bytes")
                yield piece
    except ZIP_FAULTS as err:
        raise BundleError(f"{where}: member {shown} cannot be read ({_fault(err)})") \
            from None
    if done != info.file_size:
        raise BundleError(f"{where}: member {shown} holds {done} bytes, its header says "
                          f"{info.file_size}")


def _member_sha256(z, info, where) -> str:
    digest = hashlib.sha256()
    for piece in _member_pieces(z, info, where):
        digest.update(piece)
    return digest.hexdigest()


def _read_json_member(z, info, where, limits) -> bytes:
    """The bytes of a member parsed whole (the manifest, a run.json), within limits.json_mb."""
    shown = _shown(info.filename)
    if info.file_size > limits.json_mb * MB:
        raise BundleError(f"{where}: member {shown} is {info.file_size} bytes, above the "
                          f"cap of {limits.json_mb:g} MB for a JSON file (import_limits.json_mb, "
                          "--max-json-mb)")
    return b"".join(_member_pieces(z, info, where))


def _manifest(data: bytes, where) -> dict:
    """The manifest, checked for the shape the reader relies on; BundleError otherwise."""
    try:
        manifest = json.loads(data)
    except (ValueError, RecursionError) as err:  # ValueError: JSON, UTF-8, int digits
        raise BundleError(f"{where}: {MANIFEST} is not valid JSON "
                          f"({_fault(err)})") from None
    if not isinstance(manifest, dict) or "schema" not in manifest:
        raise BundleError(f"{where}: {MANIFEST} has no schema version")
    if manifest["schema"] != SCHEMA or isinstance(manifest["schema"], bool):
        raise BundleError(f"{where}: unknown bundle schema version {manifest['schema']!r:.40}"
                          f" (this suite reads schema {SCHEMA})")
    for key in ("id", "files", "runs"):
        if key not in manifest:
            raise BundleError(f"{where}: {MANIFEST} lacks '{key}'")
    if not isinstance(manifest["id"], str) or not SHA256.match(manifest["id"]):
        raise BundleError(f"{where}: {MANIFEST} 'id' is {manifest['id']!r:.80}, expected 64 "
                          "hexadecimal digits")
    files = manifest["files"]
    if not isinstance(files, dict):
        raise BundleError(f"{where}: {MANIFEST} 'files' is a {type(files).__name__}, expected "
                          "an object {name: sha256}")
    for name, digest in files.items():
        if not isinstance(digest, str) or not SHA256.match(digest):
            raise BundleError(f"{where}: {MANIFEST} 'files' gives {_shown(name)} the checksum "
                              f"{digest!r:.80}, expected 64 hexadecimal digits")
        if name == MANIFEST:
            raise BundleError(f"{where}: {MANIFEST} lists itself in 'files'")
    runs = manifest["runs"]
    if not isinstance(runs, list):
        raise BundleError(f"{where}: {MANIFEST} 'runs' is a {type(runs).__name__}, expected a "
                          "list of run entries")
    for i, entry in enumerate(runs):
        if not isinstance(entry, dict) or not isinstance(entry.get("dir"), str):
            raise BundleError(f"{where}: {MANIFEST} 'runs' entry {i} is {entry!r:.80}, expected "
                              "an object with a 'dir'")
        bench = entry.get("benchmark")
        if bench is not None and (not isinstance(bench, str) or bench not in files):
            raise BundleError(f"{where}: {MANIFEST} run {_shown(entry['dir'])}: its benchmark "
                              f"{bench!r:.80} is not a file of the bundle")
    return manifest


def _bundle_run(bundle, entry, run_jsons, where) -> BundleRun:
    folder = entry["dir"]
    parts = _run_parts(Path(folder))
    if parts is None or not folder.removeprefix("runs/").strip("/") or ".." in folder.split("/"):
        raise BundleError(f"{where}: run folder {folder!r:.120} is not "
                          "runs/<task>/<variant>/<budget>/[<group>/]seed<S>")
    for name in REQUIRED_RUN_FILES:
        if f"{folder}/{name}" not in bundle.manifest["files"]:
            raise BundleError(f"{where}: run {folder} lacks {name}")
    run = parse_run_json(run_jsons[f"{folder}/run.json"], f"{where}: {folder}/run.json")
    if folder.rsplit("/seed", 1)[-1] != str(run["seed"]):
        raise BundleError(f"{where}: {folder}/run.json: 'seed' is {run['seed']}, but its folder "
                          f"is {folder.rsplit('/', 1)[-1]}")
    shas = {n: bundle.manifest["files"][f"{folder}/{n}"] for n in RUN_FILES
            if f"{folder}/{n}" in bundle.manifest["files"]}
    algo = run["algo"]
    return BundleRun(bundle, folder, run.get("task", parts[0]), parts[1], run["seed"], algo,
                     recorded_hyperparams(algo, run.get("hyperparams")), str(recorded_state(run)),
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
        return "local" if self.kind == "local" else f"bundle:{self.run.bundle.id}"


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
LIMIT_FLAGS = {"member_mb": "--max-member-mb", "total_mb": "--max-total-mb",
               "ratio": "--max-ratio", "json_mb": "--max-json-mb"}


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
        cmd = sub.add_parser(name, help=f"{name} BUNDLE.zip")
        cmd.add_argument("bundle")
        cmd.add_argument("--id", help="the bundle's expected full id (64 hex digits): refuse "
                                      "any other")
        for key, flag in LIMIT_FLAGS.items():
            cmd.add_argument(flag, type=float, default=getattr(Limits(), key), dest=key,
                             help=f"cap (default %(default)g; docs/results.md, Limits)")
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
            print(f"{args.out}: {len(m['runs'])} runs, {len(m['files'])} files, id {m['id']}")
        else:
            limits = Limits(**{k: getattr(args, k) for k in LIMIT_FLAGS}).check("options")
            if args.id is not None and not SHA256.match(args.id):
                raise BundleError(f"--id {_shown(args.id)}: expected a bundle's full id, 64 "
                                  "hexadecimal digits (verify prints it)")
            b = open_bundle(args.bundle, limits, args.id)
            if args.command == "verify":
                print(f"{b.name}: OK, {len(b.runs)} runs, {len(b.manifest['files'])} files, "
                      f"made {_shown(str(b.manifest.get('created')))[:40]} on "
                      f"{_shown(str(b.manifest.get('host')))[:80]}; id {b.id}")
            else:
                for run in b.runs:
                    print("\t".join(_shown(x) for x in (run.dir, run.algo, run.status)))
    except (BundleError, OSError) as err:
        sys.exit(f"error: {err}")


if __name__ == "__main__":
    _cli()
