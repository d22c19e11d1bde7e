"""The one checkpoint module of the package.

Atomic saves, weights-only loads, the newest intact checkpoint, config hashes that guard
resumes, and rsl_rl's runner on top of them. Every runner of the package (PPO, ORCHID,
hard-gated ORCHID, HARL, the baselines and the experiments) writes and reads its checkpoints
here, so one set of rules holds everywhere:

* :func:`save_checkpoint` writes a ``dict`` of tensors, dicts, lists, tuples, numbers, strings
  and ``None`` (nothing else: configs go to JSON beside the weights) to a temporary file in the
  destination folder, flushes and fsyncs it, then moves it into place with
  ``os.replace``. A crash or ``SIGKILL`` leaves the old file or the new one, never half a file.
* :func:`load_checkpoint` first verifies the file, then reads it with
  ``torch.load(weights_only=True)``: a crafted pickle cannot run code. Any failure (missing,
  truncated, damaged, unsafe, not a dict) is a :class:`CheckpointError` that names the file.
  Verification: ``torch.save`` writes a zip archive that holds a CRC-32 of every record
  (``data.pkl`` and each tensor's bytes), but ``torch.load`` never checks them, so a flipped
  byte inside a tensor loaded as intact. :func:`verify_checkpoint` reads every record with
  ``zipfile``'s ``testzip`` and refuses a record whose CRC does not match, and refuses files
  that are not zip archives (torch's legacy format carries no checksum). The CRCs were chosen
  over a digest file written beside each checkpoint because they live inside the one file
  that ``os.replace`` moves into place: there is no second file that a crash can leave out of
  step (an intact checkpoint with a stale digest, or a damaged one with none), and rsl_rl's
  own ``model_<it>.pt`` and checkpoints written before this rule carry them too. CRC-32
  detects every burst of up to 32 flipped bits and other damage with probability
  1 - 2^-32; it does not stop a deliberate edit (neither would a digest beside the file, which
  the editor rewrites too), which ``weights_only`` keeps harmless.
* :func:`latest_intact` picks the newest checkpoint of a folder that loads, skipping broken
  ones with a warning (a disk that filled up, a file damaged by hand).
* :func:`capture_run_state` / :func:`restore_run_state`: every RNG stream (torch CPU and CUDA,
  numpy, Python's ``random``), the env's buffers (state, designs, per-env Warp RNG streams,
  episode counters, adapter generators) and the algorithm's (ORCHID's running episodes), so
  that a resumed run continues exactly where the
  interrupted one was: :class:`CheckpointRunner` saves them in every checkpoint under
  ``"run_state"`` and :func:`resume_runner` restores them.
* :func:`config_hash`, :func:`write_run_config` and :func:`check_run_config`: a run folder's
  ``config.json`` is compared with the config of the run that wants to resume there; a
  different config raises :class:`ConfigMismatchError` naming the folder and the fields.
* :class:`CheckpointRunner`: rsl_rl's ``OnPolicyRunner`` whose ``save``/``load`` go through
  the functions above (rsl_rl's own loader uses ``weights_only=False``), with a training clock
  that is saved in the checkpoint (``train_seconds``) and an iteration callback (progress bars).
  :func:`resume_runner` continues a runner from the newest intact ``model_<it>.pt``.

Example::

    save_checkpoint(run / "progress.pt", {"history": history, "rng": torch.get_rng_state()})
    state = load_checkpoint(run / "progress.pt")
    ckpt = latest_intact(run)                     # newest model_<it>.pt that loads, or None
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import random
import re
import tempfile
import warnings
import zipfile
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch
from rsl_rl.runners import OnPolicyRunner

from warp_spacebot.config_io import load_json
from warp_spacebot.errors import UserError
from warp_spacebot.io import write_json
from warp_spacebot.resolve import canonical
from warp_spacebot.training.rsl_compat import (
    after_each_log,
    last_iteration,
    start_next_learn_at,
    upload_checkpoint,
)

__all__ = [
    "CheckpointError",
    "ConfigMismatchError",
    "CheckpointRunner",
    "save_checkpoint",
    "load_checkpoint",
    "verify_checkpoint",
    "latest_intact",
    "capture_run_state",
    "restore_run_state",
    "checkpoint_iteration",
    "config_hash",
    "write_run_config",
    "check_run_config",
    "resume_runner",
]


class CheckpointError(UserError, ValueError):
    """A checkpoint (or run config) cannot be written or read; the message names the file."""


class ConfigMismatchError(UserError, ValueError):
    """A run folder holds a run of another config; the message names the folder and fields."""


# ---------------------------------------------------------------------------------------------
# Saving and loading
# ---------------------------------------------------------------------------------------------

_SCALARS = (bool, int, float, str, type(None))


def _check_payload(x: Any, where: str) -> None:
    """Raise ``TypeError`` naming the first entry ``torch.load(weights_only=True)`` refuses.

    Configs, dataclasses, arrays and modules are refused too: they belong in JSON.
    """
    if isinstance(x, (torch.Tensor, torch.Size, torch.dtype, torch.device, *_SCALARS)):
        return
    if isinstance(x, Mapping):
        for k, v in x.items():
            if not isinstance(k, (str, int)):
                raise TypeError(
                    f"{where}: key {k!r} is a {type(k).__name__}; allowed: str or int keys"
                )
            _check_payload(v, f"{where}[{k!r}]")
        return
    if isinstance(x, (list, tuple)):
        for i, v in enumerate(x):
            _check_payload(v, f"{where}[{i}]")
        return
    raise TypeError(
        f"{where} is a {type(x).__module__}.{type(x).__qualname__}; allowed in a "
        "checkpoint: tensors, dicts, lists, tuples, numbers, strings and None "
        "(write configs as JSON beside the weights)"
    )


def save_checkpoint(path: str | os.PathLike, payload: dict) -> Path:
    """Write ``payload`` to ``path`` atomically and durably (``torch.save`` format).

    The data go to a temporary file in ``path``'s folder (created if needed), which is
    flushed, fsynced and moved onto ``path`` with ``os.replace``; on any failure the
    temporary file is removed and ``path`` keeps its old content.

    Args:
        path: Destination file.
        payload: A ``dict`` of tensors, dicts, lists, tuples, numbers, strings and ``None``
            (exactly what :func:`load_checkpoint` accepts back).

    Returns:
        ``Path(path)``.

    Raises:
        TypeError: ``payload`` is not a dict or holds another type (the message names the
            entry, e.g. ``payload['cfg']``).
    """
    path = Path(path)
    if not isinstance(payload, dict):
        raise TypeError(
            f"save_checkpoint({str(path)!r}): payload is a "
            f"{type(payload).__name__}; allowed: a dict"
        )
    _check_payload(payload, "payload")
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(payload, f)
            f.flush()
            os.fsync(f.fileno())
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp's 0600 -> what a plain open() gives
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        raise
    with contextlib.suppress(OSError):  # make the rename durable too (POSIX)
        dfd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)
    return path


def verify_checkpoint(file: Any, name: str) -> None:
    """Check every record of a ``torch.save`` zip archive against its stored CRC-32.

    Args:
        file: The checkpoint opened for binary reading (it is read through once; seek back
            before reading it again).
        name: The file's path, for the message.

    Raises:
        CheckpointError: The file is not a zip archive (truncated, another format, torch's
            legacy format without checksums) or a record's bytes do not match its CRC-32 (a
            damaged file). The message names the file and the record.
    """
    try:
        with zipfile.ZipFile(file) as archive:
            bad = archive.testzip()  # reads every record; the name of the first bad one
    except zipfile.BadZipFile as exc:
        raise CheckpointError(
            f"checkpoint {name!r} cannot be loaded: it is truncated or corrupt (not an intact "
            f"zip archive: {exc}); allowed: a file written by torch.save (zip format)"
        ) from None
    except Exception as exc:  # noqa: BLE001 - a read error, bad deflate data, an encrypted record
        raise CheckpointError(
            f"checkpoint {name!r} cannot be loaded: it is truncated or corrupt "
            f"({type(exc).__name__}: {exc})"
        ) from None
    if bad is not None:
        raise CheckpointError(
            f"checkpoint {name!r} cannot be loaded: it is damaged (record {bad!r} fails its "
            "CRC-32 check); allowed: an intact checkpoint"
        )


def load_checkpoint(
    path: str | os.PathLike, map_location: str | torch.device | None = "cpu"
) -> dict:
    """Verify a checkpoint (:func:`verify_checkpoint`), then read it with
    ``torch.load(weights_only=True)``: nothing damaged is used, no pickled code runs.

    The file is opened once and both steps read that one open file, so a file replaced in
    between cannot pass the check and then be loaded unchecked.

    Args:
        path: The file (written by :func:`save_checkpoint`, or any rsl_rl ``model_<it>.pt``).
        map_location: Device of the loaded tensors (``torch.load``'s argument).

    Returns:
        The checkpoint's dict.

    Raises:
        CheckpointError: The file is missing, truncated, damaged (a record fails its CRC),
            not in torch's zip format, holds objects other than tensors / containers /
            numbers (a crafted pickle), or is not a dict. The message names the file and the
            cause.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"checkpoint {str(path)!r} is not a file; allowed: a "
            "checkpoint written by this package (model_<it>.pt, ...)"
        )
    try:
        f = open(path, "rb")  # noqa: SIM115 - closed by the with below
    except OSError as exc:
        raise CheckpointError(
            f"checkpoint {str(path)!r} cannot be read ({exc.strerror or type(exc).__name__})"
        ) from None
    with f:
        is_zip = zipfile.is_zipfile(f)
        f.seek(0)
        if is_zip:
            verify_checkpoint(f, str(path))
            f.seek(0)
        try:
            with warnings.catch_warnings():  # a pickle of another protocol is refused anyway
                warnings.filterwarnings("ignore", message="Detected pickle protocol")
                data = torch.load(f, weights_only=True, map_location=map_location)
        except Exception as exc:  # truncated, corrupt or unsafe: all mean "cannot use this file"
            first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
            if "weights_only" in str(exc) or "Unsupported global" in str(exc):
                why = (
                    "it holds pickled objects other than tensors, containers and numbers "
                    "(refused: loading it could run code)"
                )
            else:
                why = f"it is truncated or corrupt ({type(exc).__name__}: {first[:120]})"
            raise CheckpointError(f"checkpoint {str(path)!r} cannot be loaded: {why}") from None
    if not is_zip:  # torch's legacy format loaded, but it holds no checksum to verify
        raise CheckpointError(
            f"checkpoint {str(path)!r} cannot be verified: it is in torch's legacy format "
            "(no CRCs); allowed: a file written by torch.save's zip format (the default "
            "since torch 1.6; load it and save it again)"
        )
    if not isinstance(data, dict):
        raise CheckpointError(
            f"checkpoint {str(path)!r} holds a {type(data).__name__}; allowed: a dict"
        )
    return data


def checkpoint_iteration(path: str | os.PathLike) -> int | None:
    """Read the iteration off a checkpoint name (``model_12.pt`` -> 12); None without digits."""
    found = re.findall(r"(\d+)", Path(path).stem)
    return int(found[-1]) if found else None


def latest_intact(folder: str | os.PathLike, pattern: str = "model_*.pt") -> Path | None:
    """Find the newest checkpoint in ``folder`` matching ``pattern`` that loads.

    "Newest" is the highest number in the name (``model_<it>.pt``), the modification time
    for names without one. Each candidate, newest first, is read with
    :func:`load_checkpoint`; one that fails (truncated, corrupt, unsafe) is skipped with a
    ``UserWarning`` naming it.

    Args:
        folder: The run folder (a missing folder has no checkpoints).
        pattern: Glob of the checkpoint names.

    Returns:
        The path, or ``None`` when there is no intact checkpoint.
    """
    folder = Path(folder)
    if not folder.is_dir():
        return None
    found = [p for p in folder.glob(pattern) if p.is_file()]

    def key(p: Path) -> tuple[float, float]:
        it = checkpoint_iteration(p)
        return (-math.inf if it is None else it, p.stat().st_mtime)

    for p in sorted(found, key=key, reverse=True):
        try:
            load_checkpoint(p)
        except CheckpointError as exc:
            warnings.warn(f"skipping {exc}", UserWarning, stacklevel=2)
            continue
        return p
    return None


# ---------------------------------------------------------------------------------------------
# RNG streams and env buffers (exact resume)
# ---------------------------------------------------------------------------------------------


def _rng_state() -> dict[str, Any]:
    """Every process-wide RNG stream as checkpoint data (tensors, numbers, strings)."""
    version, mt, gauss = random.getstate()
    name, keys, pos, has_gauss, cached = np.random.get_state()
    state: dict[str, Any] = {
        "torch": torch.get_rng_state(),
        "numpy": {
            "name": str(name),
            "keys": torch.from_numpy(np.asarray(keys, dtype=np.int64)),
            "pos": int(pos),
            "has_gauss": int(has_gauss),
            "cached": float(cached),
        },
        "python": {"version": int(version), "mt": torch.tensor(mt, dtype=torch.int64),
                   "gauss": gauss},
    }  # fmt: skip
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        state["cuda"] = list(torch.cuda.get_rng_state_all())
    return state


def _set_rng_state(state: Mapping[str, Any]) -> None:
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    keys = n["keys"].numpy().astype(np.uint32)
    np.random.set_state((n["name"], keys, n["pos"], n["has_gauss"], n["cached"]))
    py = state["python"]
    random.setstate((py["version"], tuple(int(x) for x in py["mt"].tolist()), py["gauss"]))
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(list(state["cuda"]))


def _memory(value: Any) -> tuple[int, int] | None:
    """``(address, bytes)`` of a tensor's or Warp array's data (None for generators)."""
    import warp as wp

    if isinstance(value, torch.Tensor):
        return (value.data_ptr(), value.numel() * value.element_size())
    if isinstance(value, wp.array):
        return (int(value.ptr or 0), int(value.capacity or 0))
    return None


def _tensor_list(value: Any) -> bool:
    return isinstance(value, list) and all(isinstance(x, torch.Tensor) for x in value)


def _buffers(
    obj: Any, prefix: str, seen: set[int], out: dict[str, Any], memory: set | None = None
) -> None:
    """Collect the mutable buffers of ``obj`` and of the package's objects it holds.

    Torch tensors, lists of tensors, Warp arrays, torch generators and numpy generators, keyed
    by their attribute path; the walk follows attributes that are objects of this package (the
    adapter's ``env``, a simulator it holds) and dicts, not other libraries' objects nor
    ``torch.nn.Module`` s (weights are the checkpoint's state dicts). A buffer that is another's
    zero-copy view (a Warp array and its torch tensor) is taken once.
    """
    import warp as wp

    memory = set() if memory is None else memory
    if id(obj) in seen:
        return
    seen.add(id(obj))
    items = obj.items() if isinstance(obj, dict) else vars(obj).items()
    for name, value in items:
        if not isinstance(name, str):
            continue
        key = f"{prefix}{name}"
        if isinstance(value, (torch.Tensor, wp.array, torch.Generator, np.random.Generator)):
            where = _memory(value)
            if where is not None and where[1] > 0:
                if where in memory:
                    continue
                memory.add(where)
            out[key] = value
        elif _tensor_list(value):
            out[key] = value
        elif isinstance(value, dict) or (
            hasattr(value, "__dict__")
            and type(value).__module__.startswith("warp_spacebot.")
            and not isinstance(value, (type, torch.nn.Module))
        ):
            _buffers(value, f"{key}.", seen, out, memory)


def _object_state(obj: Any, skip: Sequence[Any] = ()) -> dict[str, Any]:
    """:func:`_buffers` of ``obj`` as checkpoint data (``skip``: objects not to walk into)."""
    import warp as wp

    found: dict[str, Any] = {}
    _buffers(obj, "", {id(x) for x in skip}, found)
    state: dict[str, Any] = {}
    for key, value in found.items():
        if isinstance(value, torch.Tensor):
            state[key] = value.detach().to("cpu", copy=True)
        elif isinstance(value, list):
            state[key] = {
                "tensor_list": [t.detach().to("cpu", copy=True) for t in value],
                "devices": [str(t.device) for t in value],
            }
        elif isinstance(value, torch.Generator):
            state[key] = {"generator": value.get_state()}
        elif isinstance(value, np.random.Generator):  # 128-bit ints: JSON text
            state[key] = {"numpy_generator": json.dumps(value.bit_generator.state)}
        elif isinstance(value, wp.array):
            host = np.ascontiguousarray(value.numpy())
            state[key] = {
                "warp": torch.from_numpy(host.view(np.uint8).reshape(-1).copy()),
                "dtype": host.dtype.str,
                "shape": list(host.shape),
            }
    return state


def _set_object_state(obj: Any, state: Mapping[str, Any], skip: Sequence[Any] = ()) -> list[str]:
    """Write ``state`` back into ``obj``'s buffers in place (Warp and torch share them).

    Returns:
        The keys that could not be restored (missing in the object, or another shape).
    """
    import warp as wp

    found: dict[str, Any] = {}
    _buffers(obj, "", {id(x) for x in skip}, found)
    missed = sorted(set(state) ^ set(found))
    with torch.inference_mode():  # rsl_rl's rollout makes some buffers inference tensors
        for key, saved in state.items():
            target = found.get(key)
            if target is None:
                continue
            if isinstance(target, torch.Tensor) and isinstance(saved, torch.Tensor):
                if target.shape != saved.shape:
                    missed.append(key)
                    continue
                target.copy_(saved.to(target.device, target.dtype))
            elif isinstance(target, list) and "tensor_list" in saved:
                target[:] = [t.to(d) for t, d in zip(saved["tensor_list"], saved["devices"])]
            elif isinstance(target, torch.Generator) and "generator" in saved:
                target.set_state(saved["generator"])
            elif isinstance(target, np.random.Generator) and "numpy_generator" in saved:
                target.bit_generator.state = json.loads(saved["numpy_generator"])
            elif isinstance(target, wp.array) and "warp" in saved:
                host = saved["warp"].numpy().view(np.dtype(saved["dtype"]))
                host = host.reshape(saved["shape"])
                if tuple(target.numpy().shape) != host.shape:
                    missed.append(key)
                    continue
                wp.copy(target, wp.array(host, dtype=target.dtype, device=target.device))
            else:
                missed.append(key)
    return missed


def capture_run_state(env: Any | None = None, alg: Any | None = None) -> dict[str, Any]:
    """What a resumed run needs besides weights to continue exactly: every RNG stream and,
    with ``env`` / ``alg``, their buffers.

    Args:
        env: The training env (an rsl_rl adapter around a native env; the walk follows its
            ``env`` attribute), or None.
        alg: The algorithm (rsl_rl's PPO or a subclass of this package): the buffers it keeps
            across iterations besides its weights (e.g. ORCHID's running episode returns and
            designs), or None.

    Returns:
        ``{"rng": {...}, "env": {...}, "alg": {...}}``, checkpoint data
        (:func:`save_checkpoint`).
    """
    state: dict[str, Any] = {"rng": _rng_state()}
    if env is not None:
        state["env"] = _object_state(env)
    if alg is not None:
        state["alg"] = _object_state(alg, skip=[env])
    return state


def restore_run_state(
    state: Mapping[str, Any], env: Any | None = None, alg: Any | None = None
) -> None:
    """Restore what :func:`capture_run_state` saved (RNG streams, ``env``'s and ``alg``'s
    buffers).

    A buffer the objects no longer have, or of another shape, is left as it is with a
    ``UserWarning`` naming it (the run resumes, but not bit-identically).
    """
    if "rng" in state:
        _set_rng_state(state["rng"])
    missed = []
    if env is not None and "env" in state:
        missed += [f"env.{k}" for k in _set_object_state(env, state["env"])]
    if alg is not None and "alg" in state:
        missed += [f"alg.{k}" for k in _set_object_state(alg, state["alg"], skip=[env])]
    if missed:
        warnings.warn(
            f"resume: buffers {', '.join(missed[:6])} not restored (the run differs from the "
            "checkpoint's); the run goes on, not bit-identical to an uninterrupted one",
            UserWarning,
            stacklevel=2,
        )


# ---------------------------------------------------------------------------------------------
# Run configs
# ---------------------------------------------------------------------------------------------

#: The key :func:`write_run_config` adds to a run's config file.
HASH_KEY = "config_hash"


def _normal(config: Any) -> Any:
    """``config`` as it reads back from JSON (tuples -> lists, keys -> str)."""
    return json.loads(json.dumps(config, default=repr))


def _current_names(x: Any) -> Any:
    """``x`` with every stored ``"module:Name"`` of a moved module in its current spelling
    (:func:`warp_spacebot.resolve.canonical`): a run folder written before a module moved
    holds the same config as the code that builds it now."""
    if isinstance(x, dict):
        return {k: _current_names(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_current_names(v) for v in x]
    if isinstance(x, str) and x.startswith("warp_spacebot."):
        with contextlib.suppress(ValueError):  # not a reference: kept
            return canonical(x)
    return x


def _without(config: Mapping[str, Any], ignore: Sequence[str]) -> dict[str, Any]:
    out = _current_names(_normal(dict(config)))
    out.pop(HASH_KEY, None)
    for dotted in ignore:
        node, *path, last = [out, *dotted.split(".")]
        for k in path:
            node = node.get(k) if isinstance(node, dict) else None
        if isinstance(node, dict):
            node.pop(last, None)
    return out


def config_hash(config: Mapping[str, Any], ignore: Sequence[str] = ()) -> str:
    """Hash a JSON-ready config: 16 hex digits of SHA-256, stable across runs.

    Args:
        config: The run's resolved config (dicts, lists, numbers, strings; e.g. the
            ``jsonable`` of its dataclasses). Key order does not matter.
        ignore: Dotted paths left out of the hash: fields a resumed run may change (e.g.
            ``"harl.system_updates"``, a longer budget).
    """
    text = json.dumps(_without(config, ignore), sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _diff(a: Any, b: Any, prefix: str = "") -> list[str]:
    if isinstance(a, dict) and isinstance(b, dict):
        out = []
        for k in sorted(set(a) | set(b)):
            out += _diff(a.get(k), b.get(k), f"{prefix}.{k}" if prefix else str(k))
        return out
    return [] if a == b else [prefix or "<root>"]


def write_run_config(
    folder: str | os.PathLike,
    config: Mapping[str, Any],
    *,
    ignore: Sequence[str] = (),
    filename: str = "config.json",
) -> Path:
    """Write ``config`` and its :func:`config_hash` atomically to ``folder/filename``.

    The hash goes under ``"config_hash"``; returns the path.
    """
    data = {**_normal(dict(config)), HASH_KEY: config_hash(config, ignore)}
    return write_json(Path(folder) / filename, data)


def check_run_config(
    folder: str | os.PathLike,
    config: Mapping[str, Any],
    *,
    ignore: Sequence[str] = (),
    filename: str = "config.json",
) -> bool:
    """Whether ``folder`` holds a run of ``config`` (call before resuming there).

    Args:
        folder: The run folder.
        config: The config of the run that would resume (as :func:`write_run_config` got
            it); only its top-level keys are compared (pass ``{"harl": ...}`` to compare that
            part of a file that holds more).
        ignore: Dotted paths a resumed run may change (as for :func:`config_hash`).
        filename: The config file in the folder.

    Returns:
        True when ``folder/filename`` holds the same config (a resume may go on), False when
        there is no such file (a fresh run).

    Raises:
        ConfigMismatchError: The folder holds a run of another config (the message lists
            the differing fields).
        CheckpointError: The config file is unreadable or not a JSON object.
    """
    path = Path(folder) / filename
    if not path.is_file():
        return False
    stored = load_json(
        path,
        lambda why: CheckpointError(
            f"run config {str(path)!r} cannot be read ({why}); allowed: the JSON file the run wrote"
        ),
    )
    if not isinstance(stored, dict):
        raise CheckpointError(
            f"run config {str(path)!r} holds a {type(stored).__name__}; allowed: a JSON object"
        )
    stored = {k: stored.get(k) for k in config}
    if config_hash(stored, ignore) == config_hash(config, ignore):
        return True
    fields = _diff(_without(stored, ignore), _without(config, ignore))
    shown = ", ".join(fields[:8]) + (f" and {len(fields) - 8} more" if len(fields) > 8 else "")
    raise ConfigMismatchError(
        f"run folder {str(Path(folder))!r} holds a run of another config (fields {shown} "
        "differ); allowed: the same config to resume, another folder, or no resume"
    )


# ---------------------------------------------------------------------------------------------
# rsl_rl
# ---------------------------------------------------------------------------------------------


class CheckpointRunner(OnPolicyRunner):
    """rsl_rl's ``OnPolicyRunner`` with safe checkpoints, a saved clock and a callback.

    * ``save`` writes rsl_rl's dict (``actor_state_dict``, ``critic_state_dict``,
      ``optimizer_state_dict``, ``iter``, ``infos``, and what a PPO subclass adds) plus
      ``train_seconds`` through :func:`save_checkpoint` (atomic, fsync'ed);
    * ``save`` also stores :func:`capture_run_state` (RNG streams, env buffers) under
      ``"run_state"``;
    * ``load`` reads through :func:`load_checkpoint` (verified, ``weights_only=True``; a
      :class:`CheckpointError` names a bad file) and restores ``train_seconds``;
      :meth:`restore_run_state` then restores the RNG streams and env buffers (a resume);
    * :attr:`train_seconds`: collection + learning time [s] of the iterations whose result
      the runner holds (restored on load, so a resumed run counts its earlier iterations and
      not the ones it redoes);
    * ``on_iteration(it)`` is called after every learning iteration (``it`` its index).

    Args:
        env, train_cfg, log_dir, device: As ``OnPolicyRunner``.
        on_iteration: Optional callback ``(iteration index) -> None``.
    """

    def __init__(
        self,
        env,
        train_cfg: dict,
        log_dir: str | None = None,
        device: str = "cpu",
        *,
        on_iteration: Callable[[int], None] | None = None,
    ) -> None:
        super().__init__(env, train_cfg, log_dir=log_dir, device=device)
        self.train_seconds = 0.0
        self.on_iteration = on_iteration
        after_each_log(self, self._logged)

    def _logged(self, it: int, collect_time: float, learn_time: float) -> None:
        self.train_seconds += collect_time + learn_time
        if self.on_iteration is not None:
            self.on_iteration(it)

    def save(self, path: str, infos: dict | None = None) -> None:
        """rsl_rl's checkpoint dict plus ``train_seconds``, via :func:`save_checkpoint`."""
        saved = self.alg.save()
        saved["iter"] = last_iteration(self)
        saved["infos"] = infos
        saved["train_seconds"] = self.train_seconds
        # the RNG streams and env buffers of this moment: a resume continues exactly here
        saved["run_state"] = capture_run_state(self.env, self.alg)
        save_checkpoint(path, saved)
        upload_checkpoint(self, path)

    def load(
        self,
        path: str,
        load_cfg: dict | None = None,
        strict: bool = True,
        map_location: str | None = None,
    ) -> dict:
        """rsl_rl's load from a :func:`load_checkpoint` dict (weights only)."""
        loaded = load_checkpoint(path, map_location=map_location)
        if self.alg.load(loaded, load_cfg, strict):
            start_next_learn_at(self, loaded["iter"])
        self.train_seconds = float(loaded.get("train_seconds", 0.0))
        self.loaded_run_state = loaded.get("run_state")
        return loaded.get("infos")

    def restore_run_state(self) -> bool:
        """Restore the RNG streams and env buffers of the checkpoint :meth:`load` read.

        Only a resume does this (a checkpoint loaded for evaluation leaves the env alone).

        Returns:
            Whether that checkpoint held them (checkpoints of older versions do not).
        """
        state = getattr(self, "loaded_run_state", None)
        if not state:
            return False
        restore_run_state(state, self.env, self.alg)
        return True


def resume_runner(
    runner: OnPolicyRunner, folder: str | os.PathLike, pattern: str = "model_*.pt"
) -> int:
    """Load the newest intact checkpoint of ``folder`` into ``runner``.

    ``model_<it>.pt`` holds the state after iteration ``it``; the runner's next ``learn``
    then starts at iteration ``it + 1`` (rsl_rl itself would redo ``it``). A
    :class:`CheckpointRunner` also gets the checkpoint's RNG streams and env buffers back, so
    the resumed run continues exactly as the uninterrupted one did.

    Returns:
        The iterations done (``it + 1``), 0 when there is no intact checkpoint.
    """
    path = latest_intact(folder, pattern)
    if path is None:
        return 0
    runner.load(str(path))
    done = (checkpoint_iteration(path) or 0) + 1
    start_next_learn_at(runner, done)
    if isinstance(runner, CheckpointRunner):
        runner.restore_run_state()  # last: building and loading drew from the RNGs
    return done
