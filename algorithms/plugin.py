"""Algorithms from outside the repository (docs/own_algorithm.md): `--algo package.module:Class`.

Two kinds of class are accepted; the suite tells them apart itself.
- A **member-axis agent** subclasses algorithms.base.Agent, as the eight built-ins do, and works
  on [N, B, dim] tensors (one member per seed).
- A **single-seed agent** is plain PyTorch, the sfujim/TD3 way:
      __init__(self, obs_dim, act_dim, action_low, action_high, hp, device)
      act(self, obs, explore) -> action          obs [obs_dim] -> [act_dim]; outside the
                                                 bounds: clipped, one warning line per process
      train_step(self, batch, step) -> dict      batch: obs, act, rew, next_obs, not_done [B, .]
      state_dict(self) / load_state_dict(self, state)
      value(self, obs) -> [B]                    optional: Q(s, pi(s)) for ToyEnv's value profile
  SingleSeedAgents runs one instance per seed behind the member-axis interface. Each instance
  draws from its own random generators (torch CPU and CUDA, numpy's global, Python's
  `random`): they are swapped in around each of its calls and saved in checkpoints, so a
  member's results do not depend on the seeds beside it, and resume is bit-identical on CPU.

Both kinds declare HYPERPARAMS = {key: (default, doc[, valid range or set])} in the built-ins'
format (algorithms/registry.py) and may set DISPLAY_NAME (default: the class name).
"""
import random
import sys

import numpy as np
import torch

from algorithms.base import Agent
from algorithms.checkpoint import (CheckpointError, global_rng_state, set_global_rng_state,
                                   to_data)

SINGLE_SEED_METHODS = ("act", "train_step", "state_dict", "load_state_dict")


class PluginError(ValueError):
    """A plug-in that cannot be used; the message is one line naming the fault."""


def as_agent_class(spec: str, cls):
    """A loaded plug-in class as the training loop's agent class: a member-axis Agent as it is,
    a single-seed class behind SingleSeedAgents; PluginError if it is neither kind of agent."""
    if issubclass(cls, Agent):
        return cls
    missing = [m for m in SINGLE_SEED_METHODS if not callable(getattr(cls, m, None))]
    if missing:
        raise PluginError(f"plug-in '{spec}' is not an algorithms.base.Agent and lacks the "
                          f"single-seed method(s) {', '.join(missing)} (docs/own_algorithm.md)")
    return type(cls.__name__, (SingleSeedAgents,),
                {"PLAIN": cls, "HYPERPARAMS": cls.HYPERPARAMS,
                 "FORMER_DEFAULTS": getattr(cls, "FORMER_DEFAULTS", None) or {},
                 "DISPLAY_NAME": getattr(cls, "DISPLAY_NAME", cls.__name__),
                 "__module__": cls.__module__})


class MemberRandomness:
    """One member's random generators: the torch CPU (and CUDA) generator, numpy's and Python's
    global ones. `with rng:` swaps them in, and back out afterwards."""

    def __init__(self, seed: int):
        outer = self._get()
        random.seed(seed)
        np.random.seed(seed % 2**32)
        torch.manual_seed(seed)
        self.state = self._get()
        self._set(outer)

    # the process-wide generators, as a checkpoint saves and restores them
    _get = staticmethod(global_rng_state)
    _set = staticmethod(set_global_rng_state)

    def __enter__(self):
        self._outer = self._get()
        self._set(self.state)

    def __exit__(self, *exc):
        self.state = self._get()
        self._set(self._outer)


def _scalar(value) -> float:
    if isinstance(value, torch.Tensor):
        return float(value.detach().reshape(()).item())
    return float(value)


class SingleSeedAgents(Agent):
    """N single-seed agents (one per seed) behind the member-axis interface of the loop."""

    PLAIN = None  # the plug-in's class (set by as_agent_class)

    def __init__(self, obs_dim, act_dim, action_low, action_high, seeds, hp, device):
        super().__init__(obs_dim, act_dim, action_low, action_high, seeds, hp, device)
        self.rngs = [MemberRandomness(s) for s in self.seeds]
        self.warned_bounds = False  # one warning per process, not saved in checkpoints
        self.plain = []
        for rng in self.rngs:
            with rng:  # each instance is built from its own seed's stream
                self.plain.append(self.PLAIN(obs_dim, act_dim, np.asarray(action_low),
                                             np.asarray(action_high), dict(hp), self.device))
        for agent in self.plain:  # before the first step, not at the first checkpoint
            self.checked_state(agent)

    @torch.no_grad()
    def act(self, obs, ctx=None, explore=False):
        actions = []
        for j, (agent, rng) in enumerate(zip(self.plain, self.rngs)):
            with rng:
                a = agent.act(obs[j].to(torch.float32), explore)
            actions.append(torch.as_tensor(a, dtype=torch.float32, device=self.device)
                           .reshape(self.act_dim))
        return self.within_bounds(torch.stack(actions))

    def within_bounds(self, actions):
        """actions [N, act_dim] clipped to the action bounds. The first time one lies outside
        them, one warning line (per process: a run that resumes warns again if it recurs)."""
        outside = (actions < self.action_low) | (actions > self.action_high)
        if not self.warned_bounds and bool(outside.any()):
            self.warned_bounds = True
            member, dim = (int(i) for i in torch.nonzero(outside)[0])
            sys.stderr.write(
                f"warning: plug-in {self.PLAIN.__name__}.act returned {actions[member, dim]:.4g} "
                f"on action dimension {dim} (seed {self.seeds[member]}), outside its bounds "
                f"[{self.action_low[dim]:.4g}, {self.action_high[dim]:.4g}]; out-of-bounds "
                f"actions are clipped to the bounds (warned once)\n")
        return self.clip_action(actions)

    def update(self, batch, step):
        rows = []
        for j, (agent, rng) in enumerate(zip(self.plain, self.rngs)):
            with rng:
                out = agent.train_step({k: v[j] for k, v in batch.items()}, step) or {}
            rows.append({k: _scalar(v) for k, v in out.items()})
        keys = list(dict.fromkeys(k for row in rows for k in row))
        return {k: torch.tensor([row.get(k, float("nan")) for row in rows], device=self.device)
                for k in keys}

    def policy(self, obs):
        raise NotImplementedError("a single-seed agent acts on one observation at a time")

    @torch.no_grad()
    def state_value(self, obs):
        """value(obs) of each member for obs [N, B, obs_dim] -> [N, B]; NotImplementedError
        when the plug-in has no value() (the ToyEnv profile then says 'not applicable')."""
        if not callable(getattr(self.PLAIN, "value", None)):
            raise NotImplementedError(f"{self.PLAIN.__name__} has no value(obs)")
        values = []
        for j, (agent, rng) in enumerate(zip(self.plain, self.rngs)):
            with rng:
                values.append(torch.as_tensor(agent.value(obs[j])).reshape(-1).to(self.device))
        return torch.stack(values)

    # checkpoints: the plug-in's own state_dict() per member, and its random generators
    def checked_state(self, agent):
        """agent.state_dict(); CheckpointError (one line) if it holds anything but data: a
        checkpoint is read with torch.load(weights_only=True) (docs/own_algorithm.md)."""
        state = agent.state_dict()
        try:
            to_data(state, "state_dict()")
        except CheckpointError as error:
            raise CheckpointError(f"plug-in {self.PLAIN.__module__}:{self.PLAIN.__name__}: "
                                  f"{error}; see docs/own_algorithm.md") from None
        return state

    def checkpoint_state(self):
        return {"members": [self.checked_state(agent) for agent in self.plain],
                "rng": [rng.state for rng in self.rngs]}

    def restore_checkpoint_state(self, state):
        for agent, saved in zip(self.plain, state["members"]):
            agent.load_state_dict(saved)
        for rng, saved in zip(self.rngs, state["rng"]):
            rng.state = saved
