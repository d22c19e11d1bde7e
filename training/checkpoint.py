"""The one checkpoint module of the package.

Atomic saves, weights-only loads, the newest intact checkpoint, config hashes that guard
resumes, and rsl_rl's runner on top of them. Every runner of the package (PPO, ORCHID,
hard-gated ORCHID, HARL, the baselines and the experiments) writes and reads its checkpoints
here, so one set of rules holds everywhere:

* :func:`save_checkpoint` writes a ``dict`` of tensors, dicts, lists, tuples, numbers, strings
  and ``None`` (nothing else: configs go to JSON beside the weights) to a temporary file in the
  destination folder, flushes and fsyncs it, then moves it into place with
  ``os.replace``. A crash or ``SIGKILL`` leaves the old file or the new one, never half a file.
* :func:`load_checkpoint` reads with ``torch.load(weights_only=True)``: a crafted pickle cannot
  run code. Any failure (missing, truncated, corrupt, unsafe, not a dict) is a
  :class:`CheckpointError` that names the file.
* :func:`latest_intact` picks the newest checkpoint of a folder that loads, skipping broken
  ones with a warning (a disk that filled up, a file damaged by hand).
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
import re
import tempfile
import warnings
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import torch
from rsl_rl.runners import OnPolicyRunner

from warp_spacebot.errors import UserError
from warp_spacebot.io import write_json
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
    "latest_intact",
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


def load_checkpoint(
    path: str | os.PathLike, map_location: str | torch.device | None = "cpu"
) -> dict:
    """Read a checkpoint with ``torch.load(weights_only=True)``: no pickled code runs.

    Args:
        path: The file (written by :func:`save_checkpoint`, or any rsl_rl ``model_<it>.pt``).
        map_location: Device of the loaded tensors (``torch.load``'s argument).

    Returns:
        The checkpoint's dict.

    Raises:
        CheckpointError: The file is missing, truncated, corrupt, holds objects other than
            tensors / containers / numbers (a crafted pickle), or is not a dict. The message
            names the file and the cause.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(
            f"checkpoint {str(path)!r} is not a file; allowed: a "
            "checkpoint written by this package (model_<it>.pt, ...)"
        )
    try:
        with warnings.catch_warnings():  # a pickle of another protocol is refused below anyway
            warnings.filterwarnings("ignore", message="Detected pickle protocol")
            data = torch.load(path, weights_only=True, map_location=map_location)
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
# Run configs
# ---------------------------------------------------------------------------------------------

#: The key :func:`write_run_config` adds to a run's config file.
HASH_KEY = "config_hash"


def _normal(config: Any) -> Any:
    """``config`` as it reads back from JSON (tuples -> lists, keys -> str)."""
    return json.loads(json.dumps(config, default=repr))


def _without(config: Mapping[str, Any], ignore: Sequence[str]) -> dict[str, Any]:
    out = _normal(dict(config))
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
    try:
        stored = json.loads(path.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CheckpointError(
            f"run config {str(path)!r} cannot be read ({type(exc).__name__}: "
            f"{exc}); allowed: the JSON file the run wrote"
        ) from None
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
    * ``load`` reads through :func:`load_checkpoint` (``weights_only=True``; a
      :class:`CheckpointError` names a bad file) and restores ``train_seconds``;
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
        return loaded.get("infos")


def resume_runner(
    runner: OnPolicyRunner, folder: str | os.PathLike, pattern: str = "model_*.pt"
) -> int:
    """Load the newest intact checkpoint of ``folder`` into ``runner``.

    ``model_<it>.pt`` holds the state after iteration ``it``; the runner's next ``learn``
    then starts at iteration ``it + 1`` (rsl_rl itself would redo ``it``).

    Returns:
        The iterations done (``it + 1``), 0 when there is no intact checkpoint.
    """
    path = latest_intact(folder, pattern)
    if path is None:
        return 0
    runner.load(str(path))
    done = (checkpoint_iteration(path) or 0) + 1
    start_next_learn_at(runner, done)
    return done
