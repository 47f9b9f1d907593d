"""Checkpoints of a training process: generic agent state, random generators, environments, and
an atomic, checksummed store. See docs/checkpoint.md.

Nothing here needs to know an algorithm: `capture(agent)` walks the agent's attributes and keeps
every nn.Module (state_dict plus the plain attributes of its submodules), optimiser and scheduler
(state_dict), torch.Generator, tensor, numpy value and generator, python scalar and container,
and recurses into plain helper objects; `restore(agent, state)` loads them back IN PLACE into a
freshly constructed agent (same constructor arguments), so optimisers keep pointing at the
module parameters and aliased tensors stay aliased. Callables (methods, lambdas patched in by
tests) and the replay buffer (saved by the loop) are skipped.

The file holds data only (`to_data` / `from_data`, format 2): the store writes tensors, numbers,
strings, bools, None and lists, tuples and dicts of them, read back with
`torch.load(weights_only=True)`; numpy values, numpy generators and capture's nodes travel as
tagged dicts, an env's MuJoCo state as named arrays. A file from someone else is data: loading it
never runs code. The pickled format 1 (before 2026-12-19) is refused unless TRUST_PICKLED.
"""
import collections
import copy
import functools
import hashlib
import json
import pickle
import random
import re
import time
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from algorithms.io import write_atomic, write_json_atomic

FORMAT = 2  # 1 (until 2026-12-19): torch.save of arbitrary objects and nested pickles
PICKLED_FORMATS = (None, 1)
# --trust-old-checkpoint: load a pickled-format checkpoint once (unsafe for a file from anyone
# else: unpickling runs whatever code the file names); the run then writes format 2
TRUST_PICKLED = False
META_SUFFIX, DATA_SUFFIX = ".json", ".pt"
NAME = re.compile(r"^ckpt-(\d{12})\.json$")
DIVERGED_MARKER = "DIVERGED.json"
FRESH_HINT = "; pass --fresh (train(fresh=True)) to discard it and start over"


class CheckpointError(RuntimeError):
    """A checkpoint that cannot be used (corrupt, truncated, another configuration); one line."""


class TrainingDiverged(RuntimeError):
    """A NaN or inf in a loss (diagnostics) or a parameter; info as in run.json's divergence."""

    def __init__(self, message, info):
        self.info = info
        super().__init__(message)


# ---- generic object state ------------------------------------------------------------------------
@dataclass
class Node:
    """One captured value: kind says how to restore it."""
    kind: str
    value: object
    extra: object = None


PRIMITIVES = (type(None), bool, int, float, complex, str, bytes, torch.device, torch.dtype)
CODE = (types.FunctionType, types.MethodType, types.BuiltinFunctionType, types.BuiltinMethodType,
        functools.partial, type)
GYM_WRAPPER_SKIP = {"env", "_action_space", "_observation_space", "_metadata", "_cached_spec",
                    "_saved_kwargs", "_ezpickle_args", "_ezpickle_kwargs", "spec"}


CUSTOM_STATE = "__checkpoint_state__"


def capture(obj, skip_types=(), path="agent"):
    """{attribute: Node} for every attribute of obj worth saving (see the module docstring).
    An object with checkpoint_state() / restore_checkpoint_state(state) (the single-seed plug-in
    adapter, algorithms/plugin.py) is saved through those instead."""
    if callable(getattr(obj, "checkpoint_state", None)):
        return {CUSTOM_STATE: _capture(obj.checkpoint_state(), tuple(skip_types),
                                       f"{path}.checkpoint_state()", set())}
    return _capture_attrs(obj, tuple(skip_types), path, set())


def _capture_attrs(obj, skip, path, seen):
    out = {}
    for name, value in vars(obj).items():
        node = _capture(value, skip, f"{path}.{name}", seen)
        if node is not None:
            out[name] = node
    return out


def _capture(value, skip, path, seen):
    if skip and isinstance(value, skip):
        return None
    if isinstance(value, torch.nn.Module):
        return Node("module", value.state_dict(), _module_extras(value))
    if isinstance(value, torch.optim.Optimizer):
        return Node("optimizer", value.state_dict())
    if isinstance(value, torch.optim.lr_scheduler.LRScheduler):
        return Node("scheduler", value.state_dict())
    if isinstance(value, torch.Generator):
        return Node("generator", value.get_state(), str(value.device))
    if isinstance(value, torch.Tensor):
        return Node("tensor", value.detach())
    if isinstance(value, PRIMITIVES):
        return Node("value", value)
    if isinstance(value, (np.ndarray, np.generic, np.random.Generator, np.random.RandomState)):
        return Node("value", copy.deepcopy(value))
    if isinstance(value, CODE):
        return None  # functions, methods, classes, lambdas: code, not state
    if id(value) in seen:
        return None  # an alias of something captured already (restored through it, in place)
    if isinstance(value, (list, tuple)):
        seen.add(id(value))
        return Node(type(value).__name__, [_capture(v, skip, f"{path}[{i}]", seen)
                                           for i, v in enumerate(value)])
    if isinstance(value, dict):
        seen.add(id(value))
        return Node("dict", {k: _capture(v, skip, f"{path}[{k!r}]", seen)
                             for k, v in value.items()})
    if hasattr(value, "__dict__"):
        seen.add(id(value))
        return Node("object", _capture_attrs(value, skip, path, seen), type(value).__qualname__)
    raise CheckpointError(f"cannot checkpoint {path}: {not_data(value)}")


def _module_extras(module):
    """Plain attributes of every submodule that a state_dict misses (mode flags, counters,
    unregistered tensors)."""
    extras = {}
    for name, sub in module.named_modules():
        attrs = {k: (v.detach() if isinstance(v, torch.Tensor) else copy.deepcopy(v))
                 for k, v in vars(sub).items()
                 if (k == "training" or not k.startswith("_"))
                 and isinstance(v, PRIMITIVES + (torch.Tensor, np.ndarray, np.generic))}
        if attrs:
            extras[name] = attrs
    return extras


def restore(obj, state, path="agent"):
    """Load capture(obj)'s output back into obj (in place where possible)."""
    if CUSTOM_STATE in state:
        obj.restore_checkpoint_state(_restore(None, state[CUSTOM_STATE], path))
        return
    for name, node in state.items():
        current = getattr(obj, name, None)
        setattr(obj, name, _restore(current, node, f"{path}.{name}"))


def _restore(current, node, path):
    if node is None:
        return current
    kind, value = node.kind, node.value
    if kind in ("module", "optimizer", "scheduler"):
        if current is None:
            raise CheckpointError(f"cannot restore {path}: the fresh agent has no {kind} there")
        current.load_state_dict(value)
        if kind == "module":
            subs = dict(current.named_modules())
            for sub_name, attrs in node.extra.items():
                sub = subs.get(sub_name)
                for k, v in attrs.items():
                    if sub is not None:
                        setattr(sub, k, _restore_tensor(getattr(sub, k, None), v)
                                if isinstance(v, torch.Tensor) else v)
        return current
    if kind == "generator":
        gen = current if isinstance(current, torch.Generator) \
            else torch.Generator(device=node.extra)
        gen.set_state(value)
        return gen
    if kind == "tensor":
        return _restore_tensor(current, value)
    if kind == "value":
        return value
    if kind in ("list", "tuple"):
        currents = current if isinstance(current, (list, tuple)) and len(current) == len(value) \
            else [None] * len(value)
        items = [_restore(c, n, f"{path}[{i}]") for i, (c, n) in enumerate(zip(currents, value))]
        return items if kind == "list" else tuple(items)
    if kind == "dict":
        base = current if isinstance(current, dict) else {}
        return {k: _restore(base.get(k), n, f"{path}[{k!r}]") for k, n in value.items()}
    if kind == "object":
        if current is None or type(current).__qualname__ != node.extra:
            raise CheckpointError(f"cannot restore {path}: expected a {node.extra}")
        restore(current, value, path)
        return current
    raise CheckpointError(f"unknown checkpoint node kind {kind!r} at {path}")


def _restore_tensor(current, saved):
    if isinstance(current, torch.Tensor) and current.shape == saved.shape \
            and current.dtype == saved.dtype:
        with torch.no_grad():
            current.copy_(saved)
        return current
    device = current.device if isinstance(current, torch.Tensor) else saved.device
    return saved.to(device)


def tensors_in(state):
    """(name, tensor) for every floating tensor of a capture(): parameters, buffers, optimiser
    states, tensor attributes."""
    out = []

    def walk(name, node):
        if node is None:
            return
        if node.kind == "module":
            out.extend((f"{name}.{k}", v) for k, v in node.value.items())
        elif node.kind == "optimizer":
            for pid, st in node.value["state"].items():
                out.extend((f"{name}.state[{pid}].{k}", v) for k, v in st.items()
                           if isinstance(v, torch.Tensor))
        elif node.kind == "tensor":
            out.append((name, node.value))
        elif node.kind in ("list", "tuple"):
            for i, n in enumerate(node.value):
                walk(f"{name}[{i}]", n)
        elif node.kind == "dict":
            for k, n in node.value.items():
                walk(f"{name}[{k!r}]", n)
        elif node.kind == "object":
            for k, n in node.value.items():
                walk(f"{name}.{k}", n)

    for key, node in state.items():
        walk(key, node)
    return [(n, t) for n, t in out if isinstance(t, torch.Tensor) and t.is_floating_point()]


def first_nonfinite(named_tensors):
    """The first (name, tensor) holding a NaN or inf, or None; one host sync per device."""
    by_device = {}
    for i, (_, t) in enumerate(named_tensors):
        flag = torch.isfinite(t.detach()).all() if t.numel() else \
            torch.ones((), dtype=torch.bool, device=t.device)
        by_device.setdefault(t.device, []).append((i, flag))
    bad = []
    for items in by_device.values():
        flags = torch.stack([f for _, f in items]).cpu()
        bad += [items[int(k)][0] for k in torch.nonzero(~flags).flatten()]
    return named_tensors[min(bad)] if bad else None


# ---- the file holds data only ----------------------------------------------------------------
TAG = "__ckpt__"  # the key of a tagged dict: a value torch.load(weights_only=True) cannot hold
NATIVE = (type(None), bool, int, float, complex, str, torch.device, torch.dtype, torch.Size)
KEYS = (str, int, float, bool, type(None))
BIT_GENERATORS = {cls.__name__: cls for cls in (np.random.PCG64, np.random.PCG64DXSM,
                                                np.random.MT19937, np.random.Philox,
                                                np.random.SFC64)}
NUMPY_DTYPE = re.compile(r"^[<>|=]?[biufc]\d{1,2}$")  # numbers and bools: no objects, no records


def not_data(value) -> str:
    return (f"a {type(value).__name__} is not data (a checkpoint holds tensors, numpy arrays and "
            f"generators, numbers, strings, bools, None, and lists, tuples and dicts of them; "
            f"docs/checkpoint.md)")


def to_data(value, path="checkpoint"):
    """value as what torch.load(weights_only=True) reads back (tensors, numbers, strings, bools,
    None, lists, tuples, dicts): numpy arrays and scalars, numpy generators and capture()'s
    nodes become tagged dicts (from_data undoes it); CheckpointError naming the path of
    anything else (an object, a function, a set), so nothing is written that cannot be read."""
    kind = type(value)
    if kind in (torch.Tensor, torch.nn.Parameter):
        return compact_tensor(value)
    if kind in NATIVE:
        return value
    if kind is np.ndarray or isinstance(value, np.generic):
        array = np.asarray(value)
        if not NUMPY_DTYPE.match(array.dtype.str):
            raise CheckpointError(f"cannot checkpoint {path}: numpy dtype {array.dtype} is not "
                                  f"a number or bool")
        return {TAG: "ndarray", "dtype": array.dtype.str, "shape": list(array.shape),
                "scalar": kind is not np.ndarray, "data": _byte_tensor(array)}
    if kind is bytes:  # torch.save's pickle protocol spells b"" as a call of bytes()
        return {TAG: "bytes", "data": _byte_tensor(np.frombuffer(value, dtype=np.uint8))}
    if kind is np.random.Generator:
        return {TAG: "Generator", "state": to_data(value.bit_generator.state, path)}
    if kind is np.random.RandomState:
        return {TAG: "RandomState", "state": to_data(value.get_state(legacy=False), path)}
    if kind is Node:
        return {TAG: "node", "kind": value.kind, "value": to_data(value.value, path),
                "extra": to_data(value.extra, path)}
    if kind in (list, tuple):
        return kind(to_data(v, f"{path}[{i}]") for i, v in enumerate(value))
    if kind in (dict, collections.OrderedDict):
        out = kind()
        for k, v in value.items():
            if type(k) not in KEYS or k == TAG:
                raise CheckpointError(f"cannot checkpoint {path}: key {k!r} is not a string, "
                                      f"number, bool or None other than {TAG!r}")
            out[k] = to_data(v, f"{path}[{k!r}]")
        if hasattr(value, "_metadata"):  # a module's state_dict: its versions
            out._metadata = to_data(value._metadata, f"{path}._metadata")
        return out
    raise CheckpointError(f"cannot checkpoint {path}: {not_data(value)}")


def compact_tensor(tensor):
    """tensor itself, or, where it views part of a larger storage, a tensor of just its elements:
    torch.save writes a view's whole storage, so the filled slots [0, size) of a 1M-slot replay
    buffer on the CPU were written as all 1M (468 MB for 10 Ant-v5 transitions). A contiguous
    view gets a narrowed storage over the same memory (no copy: a checkpoint of a large buffer
    costs no second buffer in memory); any other view is copied. Parameters stay Parameters and
    requires_grad is kept; tensors of one payload that shared a storage are saved apart."""
    if tensor.layout != torch.strided:
        return tensor
    needed = tensor.numel() * tensor.element_size()
    storage = tensor.untyped_storage()
    if storage.nbytes() <= needed:
        return tensor
    if tensor.is_contiguous():
        begin = tensor.storage_offset() * tensor.element_size()
        out = torch.empty(0, dtype=tensor.dtype, device=tensor.device).set_(
            storage[begin:begin + needed], 0, tensor.shape)
    else:
        out = tensor.detach().clone(memory_format=torch.contiguous_format)
    if isinstance(tensor, torch.nn.Parameter):
        return torch.nn.Parameter(out, requires_grad=tensor.requires_grad)
    return out.requires_grad_(tensor.requires_grad)


def _byte_tensor(array):
    return torch.from_numpy(np.ascontiguousarray(array).reshape(-1).view(np.uint8).copy())


def _from_byte_tensor(tensor):
    if type(tensor) is not torch.Tensor or tensor.dtype != torch.uint8 or tensor.dim() != 1:
        raise CheckpointError("a numpy array's data is not a 1-d uint8 tensor")
    return tensor.numpy().copy()


def from_data(value):
    """to_data's inverse, on what torch.load(weights_only=True) returned. Builds nothing but
    numpy arrays, numpy generators (of the bit generators in BIT_GENERATORS) and Nodes; a
    malformed tag raises CheckpointError, KeyError, TypeError or ValueError."""
    kind = type(value)
    if kind in (list, tuple):
        return kind(from_data(v) for v in value)
    if kind not in (dict, collections.OrderedDict):
        return value
    if TAG not in value:
        out = kind((k, from_data(v)) for k, v in value.items())
        if hasattr(value, "_metadata"):
            out._metadata = from_data(value._metadata)
        return out
    tag = value[TAG]
    if tag == "ndarray":
        dtype, shape = value["dtype"], tuple(int(n) for n in value["shape"])
        if not (isinstance(dtype, str) and NUMPY_DTYPE.match(dtype)) or min(shape, default=0) < 0:
            raise CheckpointError(f"a numpy array of dtype {dtype!r}, shape {shape}")
        array = _from_byte_tensor(value["data"]).view(np.dtype(dtype)).reshape(shape)
        return array[()] if value["scalar"] else array
    if tag == "bytes":
        return _from_byte_tensor(value["data"]).tobytes()
    if tag in ("Generator", "RandomState"):
        state = from_data(value["state"])
        bit_generator = BIT_GENERATORS[state["bit_generator"]]()
        if tag == "RandomState":
            generator = np.random.RandomState(bit_generator)
            generator.set_state(state)
            return generator
        bit_generator.state = state
        return np.random.Generator(bit_generator)
    if tag == "node":
        return Node(str(value["kind"]), from_data(value["value"]), from_data(value["extra"]))
    raise CheckpointError(f"an unknown tag {tag!r}")


# ---- random generators -----------------------------------------------------------------------
def global_rng_state():
    state = {"python": random.getstate(), "numpy": np.random.get_state(),
             "torch": torch.get_rng_state(), "cuda": None}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = torch.cuda.get_rng_state_all()
    return state


def set_global_rng_state(state):
    random.setstate(state["python"])
    np.random.set_state(state["numpy"])
    torch.set_rng_state(state["torch"])
    if state["cuda"] is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


# ---- environments ----------------------------------------------------------------------------
def _layers(env):
    layers = [env]
    while hasattr(layers[-1], "env") and layers[-1] is not layers[-1].unwrapped:
        layers.append(layers[-1].env)
    return layers[:-1], layers[-1]


def _simple_vars(obj, skip=GYM_WRAPPER_SKIP):
    keep = PRIMITIVES + (np.ndarray, np.generic, np.random.Generator, np.random.RandomState)
    out = {}
    for k, v in vars(obj).items():
        if k in skip:
            continue
        if isinstance(v, keep) or isinstance(v, (list, tuple, dict)) and _is_plain(v):
            out[k] = copy.deepcopy(v)
    return out


def _is_plain(value):
    if isinstance(value, (list, tuple)):
        return all(_is_plain(v) for v in value)
    if isinstance(value, dict):
        return all(_is_plain(v) for v in value.values())
    return isinstance(value, PRIMITIVES + (np.ndarray, np.generic))


# MuJoCo state as named arrays. An MjData's main buffer holds the state (qpos, qvel, act,
# warm start, ctrl, ...) and every quantity the last step derived from it (xpos, xipos,
# cfrc_ext, sensordata, ...), which the gymnasium envs read before the next step (Ant's and
# Humanoid's rewards): restoring qpos / qvel alone is not exact. The arena (contacts,
# constraint rows, islands) is scratch that every step rebuilds first, and is not saved.
MJDATA_SCALARS = ("time", "flg_energypos", "flg_energyvel", "flg_subtreevel", "flg_rnepost",
                  "ntree_awake", "nbody_awake", "nparent_awake", "nv_awake",
                  "maxuse_stack", "maxuse_arena", "maxuse_con", "maxuse_efc")
MJDATA_VECTORS = ("energy", "solver_niter", "solver_nnz", "solver_fwdinv")
MJDATA_NOT_STATE = ("plugin", "plugin_data")  # plug-in instance ids and their memory addresses
MJMODEL_NOT_STATE = ("tex_data",)  # texture pixels: rendering only (11.8 MB in dm_control's)


@functools.lru_cache(maxsize=None)
def mjdata_buffer_fields():
    """The names of the arrays in an MjData's main buffer: MuJoCo's own list of them, the
    MJDATA_POINTERS X-macro of mjxmacro.h (the list mj_copyData copies)."""
    import mujoco

    header = Path(mujoco.__file__).parent / "include" / "mujoco" / "mjxmacro.h"
    lines = iter(header.read_text().splitlines())
    for line in lines:
        if line.startswith("#define MJDATA_POINTERS "):
            break
    names = []
    for line in lines:
        m = re.match(r"\s*X(?:NV)?\s*\(\s*\w+\s*,\s*(\w+)\s*,", line)
        if m and m.group(1) not in MJDATA_NOT_STATE:
            names.append(m.group(1))
        if not line.rstrip().endswith("\\"):
            break
    if not {"qpos", "qvel", "xipos"} <= set(names):
        raise CheckpointError(f"cannot read MJDATA_POINTERS from {header}")
    return tuple(names)


def _mjmodel_fields(model):
    return tuple(n for n in dir(model) if not n.startswith("_") and n not in MJMODEL_NOT_STATE
                 and isinstance(getattr(model, n), np.ndarray))


def mjdata_state(data):
    """An MjData as {"arrays": {name: array}, "scalars": {name: number}, "warnings": array}."""
    names = [n for n in mjdata_buffer_fields() + MJDATA_VECTORS if hasattr(data, n)]
    return {"arrays": {n: np.array(getattr(data, n)) for n in names},
            "scalars": {n: getattr(data, n) for n in MJDATA_SCALARS if hasattr(data, n)},
            "warnings": np.array([[w.number, w.lastinfo] for w in data.warning], dtype=np.int64)}


def mjmodel_state(model):
    """An MjModel's arrays (dm_control tasks move things in the model: reacher's target)."""
    return {n: np.array(getattr(model, n)) for n in _mjmodel_fields(model)}


def _copy_arrays(obj, arrays, names, what):
    """np.copyto every saved array into obj's array of that name, after checking that the
    checkpoint names exactly these arrays, each of obj's shape and dtype."""
    if type(arrays) is not dict or set(arrays) != set(names):
        raise CheckpointError(f"the checkpoint's {what} arrays are not this environment's "
                              f"(another MuJoCo version or model?)")
    for name in names:
        live, saved = getattr(obj, name), arrays[name]
        if type(saved) is not np.ndarray or saved.shape != live.shape \
                or saved.dtype != live.dtype:
            raise CheckpointError(f"the checkpoint's {what}.{name} is not this environment's "
                                  f"({getattr(saved, 'shape', type(saved).__name__)} vs "
                                  f"{live.shape} {live.dtype})")
    for name in names:
        np.copyto(getattr(obj, name), arrays[name])


def set_mjdata_state(data, state):
    names = [n for n in mjdata_buffer_fields() + MJDATA_VECTORS if hasattr(data, n)]
    _copy_arrays(data, state["arrays"], names, "MjData")
    scalars = state["scalars"]
    if type(scalars) is not dict or set(scalars) != {n for n in MJDATA_SCALARS
                                                     if hasattr(data, n)}:
        raise CheckpointError("the checkpoint's MjData scalars are not this environment's")
    for name, value in scalars.items():
        if type(value) is not type(getattr(data, name)):
            raise CheckpointError(f"the checkpoint's MjData.{name} is not this environment's")
        setattr(data, name, value)
    warnings = state["warnings"]
    if type(warnings) is not np.ndarray or warnings.shape != (len(data.warning), 2):
        raise CheckpointError("the checkpoint's MjData warnings are not this environment's")
    for w, (number, lastinfo) in zip(data.warning, warnings.tolist()):
        w.number, w.lastinfo = number, lastinfo


def set_mjmodel_state(model, arrays):
    _copy_arrays(model, arrays, _mjmodel_fields(model), "MjModel")


def _rebuild_step1_arena(physics):
    """dm_control steps with mj_step2, then mj_step1 (legacy_step, any integrator but RK4):
    its next mj_step2 reads what the last mj_step1 left in the arena (contacts, constraint
    rows). mj_step1 on the restored state computes that again, bit for bit."""
    import mujoco

    rk4 = mujoco.mjtIntegrator.mjINT_RK4.value
    if physics.legacy_step and physics.model.opt.integrator != rk4:
        mujoco.mj_step1(physics.model.ptr, physics.data.ptr)


def physics_kind(base):
    """How a base env's inner state is restored: 'mujoco' (gymnasium MuJoCo: the arrays of the
    MjData's main buffer and its scalars), 'dmc' (dm_control: the same, the model's arrays,
    the task's and environment's counters and RandomState), 'python' (ToyEnv: plain
    attributes), or None (not restorable: Box2D, PyBullet; the episode in progress restarts on
    resume)."""
    try:
        from gymnasium.envs.mujoco.mujoco_env import MujocoEnv
        if isinstance(base, MujocoEnv):
            return "mujoco"
    except ImportError:  # pragma: no cover
        pass
    import envs
    if isinstance(base, envs.ToyEnv):
        return "python"
    if isinstance(base, envs.DMCEnv):
        return "dmc"
    return None


def rng_snapshot(env):
    """The random state an env's reset() draws from (taken before each training reset, so a
    checkpoint at an episode boundary can replay the reset of a non-restorable env)."""
    _, base = _layers(env)
    snap = {"np_random": copy.deepcopy(getattr(base, "_np_random", None))}
    if physics_kind(base) == "dmc":
        snap["dmc_random"] = base._env.task.random.get_state()
    return snap


def _set_rng(env, snap):
    _, base = _layers(env)
    if snap["np_random"] is not None:
        base._np_random = copy.deepcopy(snap["np_random"])
    if "dmc_random" in snap:
        base._env.task.random.set_state(snap["dmc_random"])


def env_state(env):
    wrappers, base = _layers(env)
    space = env.action_space
    state = {"wrappers": [(type(w).__name__, _simple_vars(w)) for w in wrappers],
             "base": type(base).__name__, "rng": rng_snapshot(env),
             "action_space_rng": copy.deepcopy(getattr(space, "_np_random", None)),
             "kind": physics_kind(base), "physics": None}
    kind = state["kind"]
    if kind == "mujoco":
        state["physics"] = mjdata_state(base.data)
    elif kind == "dmc":
        inner = base._env
        state["physics"] = {"data": mjdata_state(inner.physics.data.ptr),
                            "model": mjmodel_state(inner.physics.model.ptr),
                            "env": _simple_vars(inner, skip=set()),
                            "task": _simple_vars(inner.task, skip={"_random"})}
    elif kind == "python":
        state["physics"] = _simple_vars(base, skip={"_np_random"} | GYM_WRAPPER_SKIP)
    return state


def restore_env(env, state, obs, at_boundary, pre_reset):
    """Bring a freshly made env to a checkpoint's state. Returns (obs, how):
    - "restored": the env's whole state came back (MuJoCo, DMC, ToyEnv): exact;
    - "replayed": a non-restorable env (Box2D, PyBullet) at an episode boundary: the reset that
      began the episode ran again from the same random state and gave the same observation
      (the physics engine's internals are new, so what follows is not bit-identical);
    - "restarted": a non-restorable env in mid-episode (or a replayed reset that gave another
      observation): a new episode begins."""
    wrappers, base = _layers(env)
    if [type(w).__name__ for w in wrappers] != [n for n, _ in state["wrappers"]] \
            or type(base).__name__ != state["base"]:
        raise CheckpointError("the environment's wrappers differ from the checkpoint's")

    def restore_wrappers():
        for w, (_, attrs) in zip(wrappers, state["wrappers"]):
            vars(w).update(copy.deepcopy(attrs))
        if state["action_space_rng"] is not None:
            env.action_space._np_random = copy.deepcopy(state["action_space_rng"])

    kind = state["kind"]
    if kind is not None:
        env.reset()  # build whatever a first reset builds; everything is overwritten below
        restore_wrappers()
        _set_rng(env, state["rng"])
        if kind == "mujoco":
            set_mjdata_state(base.data, state["physics"])
        elif kind == "dmc":
            inner, phys = base._env, state["physics"]
            set_mjmodel_state(inner.physics.model.ptr, phys["model"])
            set_mjdata_state(inner.physics.data.ptr, phys["data"])
            _rebuild_step1_arena(inner.physics)
            vars(inner).update(copy.deepcopy(phys["env"]))
            vars(inner.task).update(copy.deepcopy(phys["task"]))
        else:
            vars(base).update(copy.deepcopy(state["physics"]))
        return obs, "restored"
    restore_wrappers()
    if at_boundary:  # replay the reset that began this episode
        _set_rng(env, pre_reset)
        new_obs = env.reset(**({"seed": pre_reset["seed"]} if pre_reset.get("seed") is not None
                               else {}))[0]
        same = np.array_equal(np.asarray(new_obs, dtype=np.float32).view(np.uint32),
                              np.asarray(obs, dtype=np.float32).view(np.uint32))
        return new_obs, "replayed" if same else "restarted"
    _set_rng(env, state["rng"])
    return env.reset()[0], "restarted"


# ---- the store -------------------------------------------------------------------------------
def file_digest(path, chunk=1 << 22):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        while block := f.read(chunk):
            h.update(block)
    return h.hexdigest()


def is_checkpoint_file(name: str, temporary=False) -> bool:
    """A checkpoint pair's file, an orphan .pt, or the divergence marker (with temporary, also
    an interrupted save's .ckpt-* file)."""
    return bool(re.match(r"^\.?ckpt-\d{12}\." if temporary else r"^ckpt-\d{12}\.", name)) \
        or name == DIVERGED_MARKER


def group_folder(out, seeds) -> Path:
    """DIR/checkpoint/seed{S} (or seeds{a}-{b}-...): one folder per process's seed group, so
    processes that train other seeds into the same DIR (the workflow's seeds_per_job = 1) never
    share, overwrite or discard each other's checkpoints."""
    seeds = list(seeds)
    name = f"seed{seeds[0]}" if len(seeds) == 1 else "seeds" + "-".join(map(str, seeds))
    return Path(out) / "checkpoint" / name


def group_seeds(name: str):
    """The seeds a group folder's name stands for (group_folder's inverse), or None."""
    m = re.match(r"^seeds?(\d+(?:-\d+)*)$", name)
    return [int(x) for x in m.group(1).split("-")] if m else None


def checkpoints_of_other_groups(out, seeds):
    """[(folder, its seeds)] of the other seed groups under DIR/checkpoint/ that hold a
    checkpoint or divergence marker of one of these seeds: a process of these seeds would
    retrain a run that has a checkpoint of its own (a flat-layout one counts too)."""
    root, mine = Path(out) / "checkpoint", set(seeds)
    found = []
    if not root.is_dir():
        return found
    for folder in sorted(p for p in root.iterdir() if p.is_dir()):
        theirs = group_seeds(folder.name)
        if theirs is not None and theirs != list(seeds) and mine & set(theirs) and \
                any(is_checkpoint_file(p.name) for p in folder.iterdir()):
            found.append((folder, theirs))
    files = _flat_files(root)
    flat = _flat_owner(files)
    if files and (flat is None or (flat != list(seeds) and mine & set(flat))):
        found.append((root, flat))  # None: no readable record (a partial or unreadable one)
    return found


def _flat_files(root: Path):
    """Checkpoint files (pairs, orphan .pt, DIVERGED.json) directly in root, records last; a
    temporary file of an interrupted save (.ckpt-*) is nobody's checkpoint and is skipped."""
    files = [p for p in root.iterdir() if p.is_file() and is_checkpoint_file(p.name)] \
        if root.is_dir() else []
    return sorted(files, key=lambda p: (p.suffix != DATA_SUFFIX, p.name))


def _flat_owner(files):
    """The seeds of the checkpoint lying directly in DIR/checkpoint/ (the older layout), from
    its newest record (files: _flat_files, sorted by name within each kind)."""
    records = [p for p in files if NAME.match(p.name)] or \
        [p for p in files if p.name == DIVERGED_MARKER]
    try:
        return json.loads(records[-1].read_text()).get("config", {}).get("seeds")
    except (IndexError, OSError, ValueError, AttributeError):
        return None  # nothing there, or unreadable: leave it for a person to look at


def adopt_flat_checkpoint(out, folder, seeds):
    """Move a checkpoint of the older flat layout (files directly in DIR/checkpoint/) into this
    group's folder when it was written for these seeds; one of other seeds stays where it is
    for its own process. Returns True when files were moved."""
    flat = Path(out) / "checkpoint"
    files = _flat_files(flat)
    if _flat_owner(files) != list(seeds):
        return False
    Path(folder).mkdir(parents=True, exist_ok=True)
    for path in files:  # the .pt files first: a record never points at nothing
        path.rename(Path(folder) / path.name)
    return True


def upgrade_pickled(payload):
    """A checkpoint of the pickled format 1 (loaded because the user trusts it) in the form a
    format-2 checkpoint loads to: MuJoCo's nested MjData / MjModel pickles become arrays; the
    rest was the same objects. Checked to be data, so the run's next checkpoint can be saved."""
    for state in payload["envs"]:
        phys = state["physics"]
        if state["kind"] == "mujoco":
            state["physics"] = mjdata_state(pickle.loads(phys))
        elif state["kind"] == "dmc":
            phys["data"] = mjdata_state(pickle.loads(phys["data"]))
            phys["model"] = mjmodel_state(pickle.loads(phys["model"]))
    payload["format"] = FORMAT
    return from_data(to_data(payload))


class CheckpointStore:
    """DIR/checkpoint/seed{S}/ (group_folder): ckpt-{step:012d}.pt (torch.save of
    to_data(payload), read with weights_only=True) and its commit record ckpt-{step:012d}.json
    (format, step, bytes, sha256, config). The .pt is written to a temporary name, fsynced and
    renamed; the .json is written (atomically) only after it, and older pairs are deleted only
    after that: a kill at any moment leaves the previous complete pair."""

    def __init__(self, folder):
        self.folder = Path(folder)

    def _pairs(self):
        if not self.folder.is_dir():
            return []
        steps = sorted(int(m.group(1)) for p in self.folder.iterdir() if (m := NAME.match(p.name)))
        return [(s, self.folder / f"ckpt-{s:012d}{META_SUFFIX}",
                 self.folder / f"ckpt-{s:012d}{DATA_SUFFIX}") for s in steps]

    def orphans(self):
        """Checkpoint files (.pt) without their commit record (.json), oldest first."""
        if not self.folder.is_dir():
            return []
        return sorted(p for p in self.folder.iterdir()
                      if re.match(r"^ckpt-\d{12}\.pt$", p.name)
                      and not p.with_suffix(META_SUFFIX).is_file())

    def latest_meta(self):
        """The newest commit record, or None; CheckpointError if it cannot be read."""
        pairs = self._pairs()
        if not pairs:
            return None
        _, meta_path, _ = pairs[-1]
        try:
            meta = json.loads(meta_path.read_text())
            meta["step"], meta["bytes"], meta["sha256"]  # noqa: B018 (required keys)
        except (OSError, ValueError, KeyError, TypeError) as error:
            raise CheckpointError(f"checkpoint record {meta_path} is unreadable "
                                  f"({type(error).__name__}) and was not loaded{FRESH_HINT}")
        meta["path"] = str(meta_path.with_suffix(DATA_SUFFIX))
        return meta

    def load(self, meta):
        path = Path(meta["path"])
        if not path.is_file():
            raise CheckpointError(f"checkpoint {path} is missing and was not loaded{FRESH_HINT}")
        size = path.stat().st_size
        if size != meta["bytes"]:
            raise CheckpointError(f"checkpoint {path} is truncated ({size} of {meta['bytes']} "
                                  f"bytes) and was not loaded{FRESH_HINT}")
        if file_digest(path) != meta["sha256"]:
            raise CheckpointError(f"checkpoint {path} is corrupt (sha256 mismatch) and was not "
                                  f"loaded{FRESH_HINT}")
        fmt = meta.get("format")
        if fmt in PICKLED_FORMATS and not TRUST_PICKLED:
            raise CheckpointError(
                f"checkpoint {path} is in the pickled format of before 2026-12-19, which can run "
                f"code when loaded, and was not loaded; pass --fresh to discard it and start "
                f"over, or --trust-old-checkpoint to load it once if you wrote it yourself "
                f"(never for a file from anyone else)")
        if fmt not in PICKLED_FORMATS and fmt != FORMAT:
            raise CheckpointError(f"checkpoint {path} has format {fmt}, this code reads "
                                  f"{FORMAT}{FRESH_HINT}")
        try:
            if fmt in PICKLED_FORMATS:  # the user vouched for it (TRUST_PICKLED)
                return upgrade_pickled(torch.load(path, map_location="cpu", weights_only=False))
            return from_data(torch.load(path, map_location="cpu", weights_only=True))
        except Exception as error:  # noqa: BLE001 (anything but data means unusable)
            detail = f": {error}" if isinstance(error, CheckpointError) else ""
            raise CheckpointError(f"checkpoint {path} cannot be read ({type(error).__name__}"
                                  f"{detail}) and was not loaded{FRESH_HINT}")

    def save(self, payload, step, meta):
        """Write a checkpoint; returns its record (with bytes and seconds)."""
        start = time.perf_counter()
        self.folder.mkdir(parents=True, exist_ok=True)
        name = f"ckpt-{step:012d}"
        data_path = self.folder / f"{name}{DATA_SUFFIX}"
        meta_path = self.folder / f"{name}{META_SUFFIX}"
        # The .pt first (hashed, durable), then its commit record: a kill in between leaves the
        # previous complete pair, and the orphan .pt is pruned by the next save.
        written = {}

        def measure(tmp):
            written["sha256"], written["bytes"] = file_digest(tmp), tmp.stat().st_size
        data = to_data(payload)  # before any file: a value that is not data writes nothing
        write_atomic(data_path, lambda f: torch.save(data, f), mode="wb",
                     before_replace=measure)
        record = {"format": FORMAT, "step": step, "bytes": written["bytes"],
                  "sha256": written["sha256"], "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
                  **meta}
        write_json_atomic(meta_path, record)
        self.prune(keep=step)
        record["seconds"] = time.perf_counter() - start
        return record

    def prune(self, keep):
        """Delete every pair but step `keep`, and stray temporary files."""
        for path in self.folder.iterdir():
            m = re.match(r"^ckpt-(\d{12})\.(json|pt)$", path.name)
            if (m and int(m.group(1)) != keep) or path.name.startswith(".ckpt-"):
                path.unlink(missing_ok=True)

    def remove(self):
        """Delete the checkpoints, temporary files and the divergence marker (and the folder,
        when nothing else is in it)."""
        if not self.folder.is_dir():
            return
        for path in self.folder.iterdir():
            if is_checkpoint_file(path.name, temporary=True):
                path.unlink(missing_ok=True)
        try:  # DIR/checkpoint/ itself stays: another seed's process may be creating its folder
            self.folder.rmdir()
        except OSError:
            pass

    # divergence marker: a rerun of a diverged run reports it again instead of retraining
    def mark_diverged(self, info):
        self.folder.mkdir(parents=True, exist_ok=True)
        write_json_atomic(self.folder / DIVERGED_MARKER, info)

    def diverged(self):
        path = self.folder / DIVERGED_MARKER
        if not path.is_file():
            return None
        try:
            return json.loads(path.read_text())
        except (OSError, ValueError):
            return {"message": f"diverged (marker {path})"}
