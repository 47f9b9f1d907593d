"""What one training process writes per seed: eval.csv, diagnostics.csv, run.json (SeedOutput),
the diagnostics' interval means (DiagnosticsMeter) and ToyEnv's value profile (docs/design.md)."""
import json
import os
from pathlib import Path

import numpy as np
import torch

import envs
from algorithms import tracking
from algorithms.io import write_csv_atomic, write_json_atomic


class SeedOutput:
    """The three files of one seed: eval.csv, diagnostics.csv, run.json (docs/design.md)."""

    EVAL_COLUMNS = ["step", "return_mean", "return_std", "returns", "wall_s"]

    def __init__(self, folder: Path, record: dict):
        self.folder = folder
        self.folder.mkdir(parents=True, exist_ok=True)
        self.record = record
        self.eval_rows, self.diag_rows, self.diag_columns = [], [], ["step"]
        self.tracker = None  # algorithms/tracking.py: optional views of the rows
        self.replacing = False  # --fresh over a finished run: its files stay till the first eval

    def track(self, tracker):
        """Every row from now on also goes to tracker, after the rows already held."""
        self.tracker = tracker
        tracker.replay(self.eval_rows, self.diag_rows)

    def stop_tracking(self):
        if self.tracker is not None:
            self.tracker.close()
            self.tracker = None

    def add_eval(self, step, returns, wall_s):
        row = [step, f"{np.mean(returns):.6g}", f"{np.std(returns):.6g}",
               ";".join(f"{r:.6g}" for r in returns), f"{wall_s:.3f}"]
        self.eval_rows.append(row)
        self.write_eval()
        if self.tracker is not None:  # after the CSV: a view never runs ahead of it
            self.tracker.log(step, tracking.eval_scalars(row))

    def write_eval(self):
        write_csv_atomic(self.folder / "eval.csv", self.EVAL_COLUMNS, self.eval_rows)

    def add_diagnostics(self, step, values: dict):
        for key in values:
            if key not in self.diag_columns:
                self.diag_columns.append(key)
        row = {"step": step, **{k: f"{v:.6g}" for k, v in values.items()}}
        self.diag_rows.append(row)
        if self.tracker is not None:
            self.tracker.log(step, tracking.diagnostics_scalars(row))

    def write_diagnostics(self):
        rows = [[row.get(c, "") for c in self.diag_columns] for row in self.diag_rows]
        write_csv_atomic(self.folder / "diagnostics.csv", self.diag_columns, rows)

    def write_failure(self, message):
        """status "failed" and the one-line error into run.json. On a full disk the atomic
        write (a new file) fails; the record is then rewritten in place, into the blocks the
        old run.json already holds, so it never stays "running"."""
        self.record.update(status="failed", error=message)
        try:
            self.write_record()
        except OSError:
            text = json.dumps(self.record, indent=1, default=str).encode()
            try:
                fd = os.open(self.folder / "run.json", os.O_WRONLY)
                try:
                    os.write(fd, text)
                    os.ftruncate(fd, len(text))
                    os.fsync(fd)
                finally:
                    os.close(fd)
            except OSError:
                pass  # nothing more can be done: the error itself is raised to the caller

    def write_record(self, **updates):
        self.record.update(updates)
        write_json_atomic(self.folder / "run.json", self.record)


class DiagnosticsMeter:
    """Sums each diagnostic [N] on the device; one host transfer per flush, not per update."""

    def __init__(self):
        self.sums, self.counts = {}, {}

    def add(self, diagnostics: dict):
        for key, value in diagnostics.items():
            if key in self.sums:
                self.sums[key] += value
                self.counts[key] += 1
            else:
                self.sums[key], self.counts[key] = value.detach().clone(), 1

    def flush(self) -> list[dict]:
        """Per member {name: mean over the interval}; empties the meter."""
        if not self.sums:
            return []
        means = {k: (v / self.counts[k]).float().cpu().numpy() for k, v in self.sums.items()}
        self.sums, self.counts = {}, {}
        members = len(next(iter(means.values())))
        return [{k: float(v[j]) for k, v in means.items()} for j in range(members)]


def write_value_profile(agent, outputs, device, points=1001):
    """The learned state value Q(s, pi(s)) on a grid over ToyEnv's S (the paper's Fig. toy),
    and beside it the true value V_pi(s) of the learned deterministic policy, rolled out from
    every grid state (envs.toy_policy_value), so the value error needs no second run."""
    grid = np.linspace(*envs.TOY_STATE_RANGE, points, dtype=np.float32)
    obs = torch.as_tensor(grid, device=device).reshape(1, points, 1).expand(agent.members, -1, -1)
    try:
        values = agent.state_value(obs.contiguous()).cpu().numpy()
    except NotImplementedError:  # a plug-in without value(obs): "not applicable"
        values = np.full((agent.members, points), np.nan)

    @torch.no_grad()
    def policy(states):  # [N, P] float64 -> [N, P]
        x = torch.as_tensor(states, dtype=torch.float32, device=device)[..., None]
        return agent.policy(x)[..., 0].double().cpu().numpy()

    start = np.tile(grid.astype(np.float64), (agent.members, 1))
    if agent.new_context(agent.members) is None and getattr(agent, "PLAIN", None) is None:
        true_values = envs.toy_policy_value(policy, start, gamma=agent.hp.get("gamma", 0.99))
    else:  # ALH (a rollout memory) and single-seed plug-ins (one state per call): not rolled out
        true_values = np.full_like(start, np.nan)
    for output, member_values, member_true in zip(outputs, values, true_values):
        write_csv_atomic(output.folder / "value_profile.csv", ["s", "value", "true_value"],
                         [[f"{s:.6g}", f"{v:.6g}", f"{t:.6g}"]
                          for s, v, t in zip(grid, member_values, member_true)])
