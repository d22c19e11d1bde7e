"""Independent training runs in parallel: Ray when installed, local processes otherwise.

Baseline trials (sec. 5.2.2), experiment seeds and settings (sec. 5.2, 6.2) are independent
runs: each is a :class:`Job` naming an importable function and its keyword arguments, and
:func:`run_jobs` runs them

* ``"ray"``: one Ray task per job (``pip install "warp-spacebot[ray]"``), one CPU each;
* ``"process"``: a ``concurrent.futures.ProcessPoolExecutor`` with the ``spawn`` start method
  (each worker imports the package afresh: no forked Warp or torch state; a script that uses
  it needs the ``if __name__ == "__main__":`` guard, since spawn re-imports the main module:
  without it every job fails with ``BrokenProcessPool``);
* ``"serial"``: in this process, one after the other;
* ``"auto"``: Ray if it imports and ``workers > 1``, else processes if ``workers > 1``, else
  serial.

Every worker runs torch on one thread (``workers`` processes share the cores). With an
``out_dir`` each finished job's result is written atomically to ``out_dir/<key>.json`` and a
rerun skips the jobs whose file exists: an interrupted sweep resumes where it stopped (a job
that itself checkpoints can resume inside, too). Results come back as their JSON round trip
whatever the backend (tuples become lists), so a fresh, a parallel and a resumed run return
equal values. A result file that cannot be read back (damaged by hand or by the disk: not
JSON, not a JSON object) counts as not done: it is moved aside to ``<key>.json.damaged`` with
a warning and the job runs again. A failing job (an exception, a dead worker, a result that
is not JSON) does not
stop the others; once all have run, :class:`JobError` names every failed key with its error.
Interrupting :func:`run_jobs` drops the queued jobs and keeps the finished ones on disk.
:func:`session` keeps the workers (a Ray runtime or a process pool) up across several
calls.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import json
import multiprocessing
import os
import re
import traceback
import warnings
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

from warp_spacebot.config_io import json_default
from warp_spacebot.io import write_json
from warp_spacebot.resolve import resolve

__all__ = [
    "BACKENDS",
    "Job",
    "JobError",
    "check_job_key",
    "read_result",
    "resolve_backend",
    "run_jobs",
    "session",
    "call",
]

BACKENDS = ("auto", "ray", "process", "serial")

_KEY = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.=+-]*$")


def check_job_key(key: Any, where: str = "Job.key") -> str:
    """Return ``key`` if it is a job key (letters, digits and ``_.=+-``, not starting with a
    punctuation mark: one plain file or folder name, never a path), else ``ValueError``.

    Keys name files and folders inside a sweep's folder, so a key read back from a file (a
    hand-edited ``experiment.json``) is checked again before it is joined to a path.
    """
    if not (isinstance(key, str) and _KEY.match(key)):
        raise ValueError(
            f"{where}={key!r}; allowed: letters, digits and _.=+- (not starting with a "
            "punctuation mark; no path separators)"
        )
    return key


def read_result(path: str | os.PathLike) -> tuple[dict[str, Any] | None, str | None]:
    """Read a finished job's result file.

    Returns:
        ``(result, None)`` for a readable JSON object; ``(None, None)`` when there is no file;
        ``(None, why)`` when it is there but damaged (unreadable, not JSON, not an object).
    """
    if not os.path.isfile(path):
        return None, None
    try:
        with open(path, encoding="utf-8") as f:
            data = json.load(f)
    except (OSError, UnicodeDecodeError, ValueError) as exc:  # JSONDecodeError is a ValueError
        return None, f"{type(exc).__name__}: {str(exc)[:120]}"
    if not isinstance(data, dict):
        return None, f"it holds a {type(data).__name__}, not a JSON object"
    return data, None


@dataclass(frozen=True)
class Job:
    """One independent run.

    Attributes:
        key: Unique name of the job, also its result file name (letters, digits, ``_.=+-``).
        fn: ``"module:function"``; called as ``function(**kwargs)``, returns a JSON-able dict.
        kwargs: Keyword arguments (picklable; JSON-able if the sweep is to be resumed).
    """

    key: str
    fn: str
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        check_job_key(self.key)
        if not (isinstance(self.fn, str) and self.fn.count(":") == 1):
            raise ValueError(f"Job.fn={self.fn!r}; allowed: 'module:function'")


class JobError(RuntimeError):
    """Some jobs failed; :attr:`failures` maps each failed key to its traceback text."""

    def __init__(self, failures: Mapping[str, str]) -> None:
        self.failures = dict(failures)
        lines = [f"{len(self.failures)} job(s) failed:"]
        for key, tb in self.failures.items():
            last = tb.strip().splitlines()[-1] if tb.strip() else "?"
            lines.append(f"  {key}: {last}")
        super().__init__("\n".join(lines))


def call(fn: str, kwargs: Mapping[str, Any]) -> dict[str, Any]:
    """Import ``"module:function"`` (:func:`warp_spacebot.resolve.resolve`) and call it with
    ``kwargs`` on one torch thread.

    The caller's torch thread count is restored afterwards.
    """
    import torch

    target = resolve(fn)  # a moved module's old name through the one alias table
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        out = target(**dict(kwargs))
    finally:
        torch.set_num_threads(threads)
    if not isinstance(out, Mapping):
        raise TypeError(f"{fn} returned {type(out).__name__}; a job must return a dict")
    return dict(out)


def _guarded(fn: str, kwargs: Mapping[str, Any]) -> tuple[bool, Any]:
    """``(True, result)`` or ``(False, traceback text)``: a worker never raises."""
    try:
        return True, call(fn, kwargs)
    except Exception:  # noqa: BLE001 - reported per job by run_jobs
        return False, traceback.format_exc()


def _ray_available() -> bool:
    try:
        import ray  # noqa: F401
    except ImportError:
        return False
    return True


def resolve_backend(backend: str, workers: int) -> str:
    """The backend ``run_jobs`` uses for ``backend`` and ``workers`` (module docstring)."""
    if backend not in BACKENDS:
        raise ValueError(f"backend={backend!r}; allowed: {BACKENDS}")
    if not (isinstance(workers, int) and workers >= 1):
        raise ValueError(f"workers={workers!r}; allowed: an int >= 1")
    if backend == "ray" and not _ray_available():
        raise ValueError(
            "backend='ray' but ray is not installed; pip install "
            "'warp-spacebot[ray]' or use backend='process'"
        )
    if backend != "auto":
        return backend
    if workers == 1:
        return "serial"
    return "ray" if _ray_available() else "process"


def _progress(total: int, desc: str, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, unit="run", disable=not enabled)


#: Process pools kept by :func:`session`, by worker count (innermost last).
_POOLS: list[tuple[int, cf.ProcessPoolExecutor]] = []


def _spawn_pool(workers: int) -> cf.ProcessPoolExecutor:
    return cf.ProcessPoolExecutor(
        max_workers=workers, mp_context=multiprocessing.get_context("spawn")
    )


@contextlib.contextmanager
def session(backend: str, workers: int) -> Iterator[None]:
    """Keep the workers up for several :func:`run_jobs` calls (e.g. one per CMA-ES generation).

    One Ray runtime (unless Ray is already initialised) or one spawn process pool, so each
    call does not pay the workers' start-up (importing torch and Warp: seconds per worker);
    a no-op for ``"serial"``.

    Args:
        backend: One of :data:`BACKENDS` (resolved with ``workers`` as :func:`run_jobs` does).
        workers: Ray CPUs or pool processes; ``run_jobs`` calls inside with the same backend
            and worker count use them.
    """
    kind = resolve_backend(backend, workers)
    if kind == "process":
        pool = _spawn_pool(workers)
        _POOLS.append((workers, pool))
        try:
            yield
        finally:
            _POOLS.remove((workers, pool))
            pool.shutdown(wait=True, cancel_futures=True)
        return
    if kind != "ray":
        yield
        return
    import ray

    started = not ray.is_initialized()
    if started:
        ray.init(
            num_cpus=workers, include_dashboard=False, log_to_driver=False, configure_logging=False
        )
    try:
        yield
    finally:
        if started:
            ray.shutdown()


def run_jobs(
    jobs: Sequence[Job],
    *,
    out_dir: str | os.PathLike | None = None,
    workers: int = 1,
    backend: str = "auto",
    progress: bool = True,
    desc: str = "runs",
) -> dict[str, dict[str, Any]]:
    """Run ``jobs`` (module docstring) and return ``{key: result}`` in job order.

    Args:
        jobs: The runs; keys must be unique.
        out_dir: Result folder (``<key>.json`` per job, resumable), or ``None``.
        workers: Parallel workers (processes or Ray CPUs).
        backend: One of :data:`BACKENDS`.
        progress: Show a tqdm bar.
        desc: The bar's label.

    Raises:
        JobError: After every job has run, if any failed (the finished ones are on disk).
    """
    keys = [j.key for j in jobs]
    if len(set(keys)) != len(keys):
        dup = sorted({k for k in keys if keys.count(k) > 1})
        raise ValueError(f"run_jobs: duplicate job keys {dup}")
    kind = resolve_backend(backend, workers)
    results: dict[str, dict[str, Any]] = {}
    todo: list[Job] = []
    for job in jobs:
        path = None if out_dir is None else os.path.join(out_dir, f"{job.key}.json")
        done, why = (None, None) if path is None else read_result(path)
        if why is not None:  # kept for a look, out of the way of the rerun's atomic write
            os.replace(path, path + ".damaged")
            warnings.warn(
                f"job result {path!r} is damaged ({why}); moved to {path + '.damaged'!r}, "
                f"running job {job.key!r} again",
                UserWarning,
                stacklevel=2,
            )
        if done is not None:
            results[job.key] = done
        else:
            todo.append(job)
    failures: dict[str, str] = {}

    def finish(job: Job, ok: bool, value: Any) -> None:
        if ok:
            try:  # every backend returns what a resumed run reads back: the JSON round trip
                value = json.loads(json.dumps(value, default=json_default))
            except (TypeError, ValueError):
                ok, value = False, traceback.format_exc()
        if not ok:
            failures[job.key] = value
            return
        results[job.key] = value
        if out_dir is not None:
            write_json(os.path.join(out_dir, f"{job.key}.json"), value)

    with _progress(len(jobs), desc, progress) as bar:
        bar.update(len(jobs) - len(todo))
        if not todo:
            pass
        elif kind == "serial":
            for job in todo:
                finish(job, *_guarded(job.fn, job.kwargs))
                bar.update(1)
        elif kind == "process":
            kept = next((p for w, p in reversed(_POOLS) if w == workers), None)
            pool = kept or _spawn_pool(min(workers, len(todo)))
            futures = {}
            try:
                futures = {pool.submit(_guarded, j.fn, dict(j.kwargs)): j for j in todo}
                for fut in cf.as_completed(futures):
                    try:
                        out = fut.result()
                    except Exception:  # noqa: BLE001 - a worker died (BrokenProcessPool, ...)
                        out = (False, traceback.format_exc())
                    finish(futures[fut], *out)
                    bar.update(1)
            except BaseException:
                # interrupted: drop the queued jobs; the finished ones are on disk
                for fut in futures:
                    fut.cancel()
                if kept is None:
                    pool.shutdown(wait=False, cancel_futures=True)
                raise
            if kept is None:
                pool.shutdown(wait=True)
        else:
            import ray

            with session("ray", workers):
                remote = ray.remote(num_cpus=1)(_guarded)
                refs = {remote.remote(j.fn, dict(j.kwargs)): j for j in todo}
                pending = list(refs)
                while pending:
                    ready, pending = ray.wait(pending, num_returns=1)
                    try:
                        out = ray.get(ready[0])
                    except Exception:  # noqa: BLE001 - the worker died
                        out = (False, traceback.format_exc())
                    finish(refs[ready[0]], *out)
                    bar.update(1)
    if failures:
        raise JobError(failures)
    return {k: results[k] for k in keys}
