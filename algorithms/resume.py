"""Stop and go on: the checkpoint a run resumes from, and what a checkpoint of the training loop
holds and how it is put back (docs/checkpoint.md; the stages a run may pause at are
algorithms/stages.py). The loop itself (algorithms/train.py) calls open_checkpoint() before it
starts, snapshot() at a checkpoint and restore() to go on; the files and their format are
algorithms/checkpoint.py's.
"""
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from algorithms import checkpoint as ckpt
from algorithms.checkpoint import CheckpointError, CheckpointStore, TrainingDiverged
from algorithms.io import git_commit
from algorithms.outputs import SeedOutput
from algorithms.run_identity import config_difference


def paused_state(out, seeds, stage, same_config):
    """The step every seed is paused at when all are paused at `stage` or beyond with this
    configuration (nothing to do), else None."""
    done = []
    for s in seeds:
        try:
            record = json.loads((Path(out) / f"seed{s}" / "run.json").read_text())
        except (OSError, ValueError):
            return None
        if not isinstance(record, dict) or record.get("status") != "paused" \
                or not isinstance(record.get("steps_done"), int) or record["steps_done"] < stage \
                or same_config(record) is not None:
            return None
        done.append(record["steps_done"])
    return min(done) if done else None


def open_checkpoint(out, seeds, config, resume, fresh, restart_if_unusable):
    """The store of this seed group and what to resume from: (store, meta, payload, discarded).
    fresh: remove this group's checkpoint and every other group's of one of these seeds first;
    otherwise another group's checkpoint of one of these seeds is refused (CheckpointError), and
    an unusable one of this group raises, or with restart_if_unusable is discarded (discarded:
    why) and the run starts over."""
    store = CheckpointStore(ckpt.group_folder(out, seeds))
    if ckpt.adopt_flat_checkpoint(out, store.folder, seeds):
        sys.stderr.write(f"moved the checkpoint of seeds {seeds} into {store.folder} "
                         f"(one folder per seed group now)\n")
    others = ckpt.checkpoints_of_other_groups(out, seeds)
    if fresh:
        for folder in [store.folder] + [folder for folder, _ in others]:
            CheckpointStore(folder).remove()
    elif resume and others:
        folder, theirs = others[0]
        if theirs is None:
            raise CheckpointError(f"{folder} holds a checkpoint without a readable record (partial "
                                  f"or unreadable, of unknown seeds), which this process (seeds "
                                  f"{seeds}) may train again{ckpt.FRESH_HINT}")
        raise CheckpointError(
            f"{folder} holds a checkpoint or divergence record of seed(s) {theirs}, which this "
            f"process (seeds {seeds}) would train again; rerun with those seeds to resume (or "
            f"see) it{ckpt.FRESH_HINT}")
    meta = payload = discarded = None
    if resume:
        try:
            meta, payload = load_checkpoint(store, config)
        except CheckpointError as error:
            if not restart_if_unusable:
                raise
            discarded = str(error).replace(ckpt.FRESH_HINT, "")
            sys.stderr.write(f"warning: {discarded}; discarding it and starting over\n")
            store.remove()
    if meta is None and resume and not discarded and \
            any((out / f"seed{s}" / "run.json").is_file() for s in seeds):
        sys.stderr.write("no checkpoint: starting from step 0\n")
    return store, meta, payload, discarded


def load_checkpoint(store, config):
    """(record, payload) of the checkpoint to resume, or (None, None) when there is none.
    Raises TrainingDiverged when this configuration diverged before, CheckpointError when the
    checkpoint (or divergence marker) is unusable or belongs to another configuration."""
    marker = store.diverged()
    if marker is not None:
        difference = config_difference(marker.get("config", {}), config)
        if difference is None:
            raise TrainingDiverged(marker.get("message", "diverged"), marker)
        raise CheckpointError(f"{store.folder} holds the divergence record of another run "
                              f"({difference}){ckpt.FRESH_HINT}")
    meta = store.latest_meta()
    if meta is None:
        orphans = store.orphans()
        if orphans:
            raise CheckpointError(f"partial checkpoint: {orphans[-1]} has no commit record "
                                  f"({orphans[-1].with_suffix(ckpt.META_SUFFIX).name}), so it "
                                  f"cannot be verified and was not loaded{ckpt.FRESH_HINT}")
        return None, None
    difference = config_difference(meta.get("config", {}), config)
    if difference:
        raise CheckpointError(f"{store.folder} holds a checkpoint of another run ({difference}); "
                              f"rerun the original command to resume it{ckpt.FRESH_HINT}")
    payload = store.load(meta)
    if payload.get("format") != ckpt.FORMAT:
        raise CheckpointError(f"checkpoint {meta['path']} has format {payload.get('format')}, "
                              f"this code reads {ckpt.FORMAT}{ckpt.FRESH_HINT}")
    embedded = payload.get("config") if isinstance(payload, dict) else None
    difference = config_difference(embedded, config) if isinstance(embedded, dict) else \
        "no configuration inside"
    if difference:
        raise CheckpointError(f"checkpoint {meta['path']} does not match its own record "
                              f"({difference}) and was not used{ckpt.FRESH_HINT}")
    return meta, payload


def snapshot(run, agent_state):
    """What a checkpoint of `run` at its step boundary holds (restore() reads it back); the
    agent's state is captured (and checked finite) by the caller."""
    return {
        "format": ckpt.FORMAT, "step": run.step, "config": run.config,
        "agent": agent_state, "replay": run.buffer.state_dict(),
        "rng": ckpt.global_rng_state(),
        "envs": [ckpt.env_state(env) for env in run.train_envs],
        "pre_reset": run.pre_reset, "episode_start": np.asarray(run.episode_start).copy(),
        "obs": run.obs.copy(), "ctx": run.ctx,
        "meter": {"sums": run.meter.sums, "counts": run.meter.counts},
        "outputs": [{"record": o.record, "eval_rows": o.eval_rows, "diag_rows": o.diag_rows,
                     "diag_columns": o.diag_columns} for o in run.outputs],
        "loop": {"updates": run.updates, "update_time": run.update_time,
                 "wall_s": time.time() - run.start, "pending_eval": run.pending_eval,
                 "last_eval": run.progress.last_eval if run.progress else float("nan")},
    }


def restore(run, meta, payload):
    """Load a checkpoint's payload into a freshly built run (algorithms.train._Run): agent,
    replay, environments (restored exactly, replayed, or restarted: docs/checkpoint.md), the
    partial diagnostics interval, the rows written so far, and last the global generators."""
    ckpt.restore(run.agent, payload["agent"])
    run.buffer.load_state_dict(payload["replay"])
    run.agent.attach_replay(run.buffer)
    run.step = payload["step"]
    loop = payload["loop"]
    run.updates, run.update_time = loop["updates"], loop["update_time"]
    run.pending_eval = loop["pending_eval"]
    run.pre_reset = payload["pre_reset"]
    run.episode_start = payload["episode_start"].copy()
    obs, how = payload["obs"].copy(), []
    for j, (env, state) in enumerate(zip(run.train_envs, payload["envs"])):
        obs[j], outcome = ckpt.restore_env(env, state, obs[j], bool(run.episode_start[j]),
                                           run.pre_reset[j])
        how.append(outcome)
        if outcome == "restarted":
            run.pre_reset[j] = state["rng"]
            run.episode_start[j] = True
    restarted = [j for j, outcome in enumerate(how) if outcome == "restarted"]
    run.obs = obs
    run.ctx = to_device(payload["ctx"], run.device)
    if restarted:
        mask = torch.zeros(run.members, dtype=torch.bool, device=run.device)
        mask[restarted] = True
        run.ctx = run.agent.reset_context(run.ctx, mask)
    run.meter.sums = to_device(payload["meter"]["sums"], run.device)
    run.meter.counts = dict(payload["meter"]["counts"])
    run.ckpt_info = {**payload["checkpoint_info"], "dir": str(run.store.folder),
                      "every": run.every}
    run.start = time.time() - loop["wall_s"]
    if run.progress:
        run.progress.last_eval = loop["last_eval"]
    resume = {"step": run.step, "exact": all(outcome == "restored" for outcome in how),
              "episode_restarted": bool(restarted),
              "restarted_seeds": [run.seeds[j] for j in restarted],
              "replayed_seeds": [run.seeds[j] for j, o in enumerate(how) if o == "replayed"],
              "pending_eval": run.pending_eval, "checkpoint": Path(meta["path"]).name,
              "at": time.strftime("%Y-%m-%dT%H:%M:%S"), "git_commit": git_commit()}
    for saved in payload["outputs"]:
        output = SeedOutput(run.out / f"seed{saved['record']['seed']}", saved["record"])
        output.eval_rows, output.diag_rows = saved["eval_rows"], saved["diag_rows"]
        output.diag_columns = saved["diag_columns"]
        output.record.setdefault("resumes", []).append(resume)
        output.record.pop("until", None)
        output.record.update(status="running", checkpoint=run.ckpt_info, hyperparams=run.hp)
        # the rows as of the checkpoint: anything written after it is dropped
        output.write_eval()
        output.write_diagnostics()
        output.write_record()
        run.outputs.append(output)
    ckpt.set_global_rng_state(payload["rng"])  # last: nothing above may draw from them
    sys.stderr.write(f"resuming from {meta['path']} at step {run.step}"
                     + (f" (episode restarted for seed(s) {resume['restarted_seeds']})"
                        if restarted else "") + "\n")


def to_device(tree, device):
    """Every tensor of a (nested list / tuple / dict) value moved to device."""
    if isinstance(tree, torch.Tensor):
        return tree.to(device)
    if isinstance(tree, (list, tuple)):
        return type(tree)(to_device(v, device) for v in tree)
    if isinstance(tree, dict):
        return {k: to_device(v, device) for k, v in tree.items()}
    return tree
