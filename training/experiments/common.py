"""What both experiments share: run folders, the experiment folder, ``--only``, tables, plots.

* run folders: a job's ``runs/<key>`` folder with its ``console.log``, job keys, one torch
  thread per job, the tiny PPO budget;
* :func:`select`: the ``--only`` tokens;
* the experiment folder: ``experiment.json`` (the planned jobs, the budget check), the
  finished jobs (:func:`load_results`), running the planned jobs;
* tables: :func:`summarise` (mean and sample std over seeds), grouping, formatting;
* plotting: matplotlib without a display, atomic PNG writes, panels, box plots.
"""

from __future__ import annotations

import contextlib
import dataclasses
import fnmatch
import glob
import hashlib
import json
import os
import re
import time
import warnings
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

import numpy as np

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.errors import UserError
from warp_spacebot.io import atomic_path, write_json
from warp_spacebot.training.parallel import Job, JobError, check_job_key, read_result, run_jobs

__all__ = [
    "RunOptions",
    "ExperimentFolderError",
    "PRESETS",
    "job_states",
    "read_experiment",
    "run_file",
    "provenance",
    "provenance_markdown",
    "select",
    "load_results",
    "summarise",
]

#: The module a job's :attr:`~warp_spacebot.training.parallel.Job.fn` names: the package
#: :mod:`warp_spacebot.training.experiments`, which re-exports every job function (so
#: ``experiment.json`` names ``warp_spacebot.training.experiments:<job>``, wherever the job
#: function is defined).
_PACKAGE = __name__.rpartition(".")[0]

#: The experiments' presets (:func:`~warp_spacebot.training.experiments.orchid_experiment_config`,
#: :func:`~warp_spacebot.training.experiments.harl_experiment_config`).
PRESETS = ("quick", "thesis")


# ---------------------------------------------------------------------------------------------
# Run folders and jobs
# ---------------------------------------------------------------------------------------------


def _slug(text: str) -> str:
    """A job-key-safe version of ``text`` (task names contain ``/``)."""
    return re.sub(r"[^A-Za-z0-9_.=+-]+", "-", text).strip("-.")


def _fingerprint(data: Any) -> str:
    return hashlib.sha1(json.dumps(data, sort_keys=True, default=repr).encode()).hexdigest()[:8]


class ExperimentFolderError(UserError, ValueError):
    """A file of an experiment folder is unreadable or names a path outside the folder; the
    message names the file, the value and what is allowed."""


def _run_dir(out_root: str, key: str) -> str:
    return os.path.join(out_root, "runs", check_job_key(key, "job key"))


def run_file(out_root: str, value: Any, key: str, where: str) -> str:
    """The path a job result names (e.g. an expert's ``checkpoint``), checked again as read.

    Args:
        out_root: The experiment folder.
        value: The stored path, relative to ``out_root``.
        key: The job whose run folder it must lie in (``runs/<key>/``).
        where: The file and field it was read from, for the message.

    Returns:
        ``out_root/value``.

    Raises:
        ExperimentFolderError: ``value`` is not a relative path to a plain file name
            directly in ``runs/<key>/`` (a hand-edited result could point anywhere).
    """
    run = _run_dir(out_root, key)
    ok = isinstance(value, str) and not os.path.isabs(value) and "\x00" not in value
    if ok:
        parts = os.path.normpath(value).split(os.sep)
        ok = parts[:2] == ["runs", key] and len(parts) == 3 and bool(re.fullmatch(
            r"[A-Za-z0-9][A-Za-z0-9_.=+-]*", parts[2]))  # fmt: skip
    if not ok:
        raise ExperimentFolderError(
            f"{where}={value!r} is not allowed: a file directly in {os.path.join('runs', key)!r} "
            f"of the experiment folder {out_root!r}, as a relative path"
        )
    return os.path.join(run, os.path.basename(value))


@contextlib.contextmanager
def _console_log(run_dir: str):
    """Send the run's console output to ``run_dir/console.log``: rsl_rl prints every
    iteration, and the runs' own tqdm bars (stderr) would garble the experiment's bar.

    A streamed log, not a result: it is written as the run goes so that a long run can be
    followed with ``tail -f``; results go through atomic writes.
    """
    os.makedirs(run_dir, exist_ok=True)
    with (
        open(os.path.join(run_dir, "console.log"), "w") as f,
        contextlib.redirect_stdout(f),
        contextlib.redirect_stderr(f),
    ):
        yield


def _torch_one_thread() -> None:
    import torch

    torch.set_num_threads(1)


def _tiny_ppo(ppo):
    from warp_spacebot.training.ppo import TINY

    return dataclasses.replace(ppo, **{k: v for k, v in TINY.items() if k != "max_iterations"})


def provenance(argv: Sequence[str] | None = None) -> dict[str, Any]:
    """What produced a report: ``{"command", "commit", "machine", "versions", "finished"}``.

    ``command`` is the ``spacebot`` command line (from ``argv``, default ``sys.argv``; a run
    that did not come from the console script names its program); ``commit`` the git HEAD of
    the package's checkout with ``-dirty`` when tracked files differ from it (None outside a
    checkout); ``machine`` the platform and CPU count; ``math`` the CPU's widest vector
    instruction set and ``MKL_CBWR`` (the math library's reproducible mode, which ``spacebot
    experiment`` pins: without it MKL picks its kernels by that instruction set, and a PPO run
    on an AVX2 host differs from one on an AVX-512 host) and ``torch_cpu``, the instruction
    set of torch's own vectorised kernels (``ATEN_CPU_CAPABILITY``; MKL_CBWR does not pin it,
    and a run with other kernels gives other numbers; ``spacebot experiment`` pins both,
    :mod:`warp_spacebot.reproducibility`); ``finished`` the UTC time.
    """
    import platform
    import shlex
    import subprocess
    import sys
    from datetime import datetime, timezone

    argv = list(sys.argv if argv is None else argv)
    prog = os.path.basename(argv[0]) if argv else "?"
    command = shlex.join(["spacebot" if prog == "spacebot" else prog, *argv[1:]])
    here = os.path.dirname(os.path.abspath(__file__))
    commit = None
    try:
        git = ["git", "-C", here]
        head = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True)
        if head.returncode == 0:
            dirty = subprocess.run(
                [*git, "status", "--porcelain", "--untracked-files=no"],
                capture_output=True,
                text=True,
            ).stdout.strip()
            commit = head.stdout.strip() + ("-dirty" if dirty else "")
    except OSError:
        pass
    import torch
    import warp

    from warp_spacebot.reproducibility import vector_isa

    return {
        "command": command,
        "commit": commit,
        "machine": f"{platform.system()} {platform.machine()}, {os.cpu_count()} CPUs, "
        f"{platform.python_implementation()} {platform.python_version()}",
        "versions": {"torch": torch.__version__, "warp": warp.config.version},
        "math": {
            "isa": vector_isa(),
            "MKL_CBWR": os.environ.get("MKL_CBWR"),
            "torch_cpu": torch.backends.cpu.get_cpu_capability(),
        },
        "finished": datetime.now(timezone.utc).strftime("%Y-%m-%dT%H:%M:%SZ"),
    }


def budget_line(report: Mapping[str, Any]) -> str:
    """The first line of a ``report.md``: the preset of ``report["config"]`` (tiny or not),
    its seeds and the finished runs."""
    cfg = report["config"]
    tiny = " (tiny)" if cfg.get("tiny") else ""
    runs = report["runs"]
    return f"Preset `{cfg['preset']}`{tiny}, {cfg['seeds']} seed(s); {runs} finished run(s)."


def provenance_markdown(report: Mapping[str, Any]) -> list[str]:
    """The report's provenance (:func:`provenance`, ``wall_seconds``, ``workers``) as
    Markdown lines, or none for a report without it."""
    prov = report.get("provenance") or {}
    if not prov:
        return []
    wall = report.get("wall_seconds")
    math = prov.get("math")  # absent in reports written before it was recorded
    torch_cpu = f", torch kernels {math['torch_cpu']}" if math and math.get("torch_cpu") else ""
    machine = prov["machine"] + (
        f" ({math['isa']}, MKL_CBWR={math['MKL_CBWR']}{torch_cpu})" if math else ""
    )
    return [
        f"Command: `{prov['command']}` at commit `{prov['commit']}` on {machine} "
        f"({report.get('workers', '?')} worker(s)); this invocation took "
        f"{'?' if wall is None else f'{wall / 60:.1f} min'}, finished {prov['finished']}.",
        "",
    ]


# ---------------------------------------------------------------------------------------------
# Selection
# ---------------------------------------------------------------------------------------------


def select(ids: Sequence[str], only: Sequence[str] | None) -> list[str]:
    """The ids that ``only`` selects (all of them for ``None``).

    A token selects an id when it equals the id, equals one of its ``.``-separated parts
    (``cartpole``, ``pid``, ``orchid-k1``, ``harl-a``, ``cartpole-pole``), is the first part's
    ``-``-separated prefix (``bipedal`` for ``bipedal-whole-A.*``, ``space`` for
    ``space-pm-grasp.*``), or matches it as a shell pattern (``cartpole.ppo.orchid-*``). A token
    that selects nothing is an error.
    """
    if not only:
        return list(ids)
    chosen: set[str] = set()
    for token in only:
        hit = [
            i
            for i in ids
            if token == i
            or token in i.split(".")
            or i.split(".")[0].startswith(token + "-")
            or fnmatch.fnmatchcase(i, token)
        ]
        if not hit:
            raise ValueError(f"--only {token!r} selects nothing; known settings: {list(ids)}")
        chosen.update(hit)
    return [i for i in ids if i in chosen]


# ---------------------------------------------------------------------------------------------
# The experiment folder
# ---------------------------------------------------------------------------------------------


def load_results(out_root: str, experiment: str) -> list[dict[str, Any]]:
    """Every finished job result in ``out_root/jobs`` whose ``experiment`` is ``experiment``,
    sorted by file name; a damaged result file is left out with a ``UserWarning`` (the next
    run of its job replaces it)."""
    out = []
    for path in sorted(glob.glob(os.path.join(glob.escape(out_root), "jobs", "*.json"))):
        d, why = read_result(path)
        if why is not None:
            warnings.warn(f"leaving out the damaged job result {path!r} ({why})", UserWarning,
                          stacklevel=2)  # fmt: skip
            continue
        if d is not None and d.get("experiment") == experiment:
            out.append(d)
    return out


def read_experiment(out_root: str) -> dict[str, Any] | None:
    """``out_root/experiment.json`` with its job keys checked again, or None when absent.

    Raises:
        ExperimentFolderError: The file is not a JSON object, its ``jobs`` not a list of
            objects, or a job's ``key`` is not a job key (a path: it would name folders
            outside ``out_root/runs``).
    """
    path = os.path.join(out_root, "experiment.json")
    data, why = read_result(path)
    if why is not None:
        raise ExperimentFolderError(
            f"{path!r} cannot be read ({why}); allowed: the experiment.json an experiment "
            "wrote (or another --out)"
        )
    if data is None:
        return None
    jobs = data.get("jobs", [])
    if not isinstance(jobs, list) or not all(isinstance(j, dict) for j in jobs):
        raise ExperimentFolderError(
            f"{path!r}: 'jobs' is a {type(jobs).__name__}; allowed: a list of job objects"
        )
    for i, j in enumerate(jobs):
        try:
            check_job_key(j.get("key"), f"{path}: jobs[{i}].key")
        except ValueError as exc:
            raise ExperimentFolderError(str(exc)) from None
    return data


def job_states(jobs: Iterable[Job], out_root: str) -> dict[str, str]:
    """What a run of ``jobs`` into ``out_root`` would do with each (for ``--dry-run``).

    Returns:
        Key -> ``"done"`` (its result file reads back: reused), ``"damaged"`` (a result file
        that does not read back: run again), ``"resume"`` (its run folder exists: the job
        resumes there) or ``"run"`` (nothing yet).
    """
    out = {}
    for j in jobs:
        done, why = read_result(os.path.join(out_root, "jobs", f"{j.key}.json"))
        if done is not None:
            out[j.key] = "done"
        elif why is not None:
            out[j.key] = "damaged"
        elif os.path.isdir(_run_dir(out_root, j.key)):
            out[j.key] = "resume"
        else:
            out[j.key] = "run"
    return out


def _write_experiment(
    out_root: str, name: str, cfg, jobs: Iterable[Job], skipped: Mapping[str, str]
) -> None:
    """Write ``experiment.json``; refuse a folder that holds the same experiment at another
    budget (its finished jobs would be reused as if they were comparable)."""
    budget = cfg.budget()
    old = read_experiment(out_root)  # keys checked again: a hand-edited file cannot escape
    if old is not None:
        if old.get("experiment") != name or old.get("budget") != json.loads(
            json.dumps(to_jsonable(budget))
        ):
            from warp_spacebot.training.checkpoint import ConfigMismatchError

            raise ConfigMismatchError(
                f"--out {out_root} holds a {old.get('experiment')!r} experiment with budget "
                f"{old.get('budget')}; this one is {name!r} with {budget}: use another --out"
            )
    planned = {} if old is None else {j["key"]: j for j in old.get("jobs", [])}
    for j in jobs:  # the union over invocations (--only subsets, more --seeds)
        planned[j.key] = {"key": j.key, "fn": j.fn, "kwargs": to_jsonable(dict(j.kwargs))}
    write_json(
        os.path.join(out_root, "experiment.json"),
        {
            "experiment": name,
            "budget": to_jsonable(budget),
            "config": to_jsonable(cfg),
            "jobs": list(planned.values()),
            "skipped": dict(skipped),
        },
    )


def start_experiment(
    out_root: str, name: str, cfg, jobs: Iterable[Job], skipped: Mapping[str, str]
) -> None:
    """Create ``out_root``, say what is skipped and write ``experiment.json``
    (:func:`_write_experiment`): the start of every ``run_*_experiment``."""
    os.makedirs(out_root, exist_ok=True)
    for sid, reason in skipped.items():
        print(f"skipping {sid}: {reason}")
    _write_experiment(out_root, name, cfg, jobs, skipped)


def run_entries(
    started: Mapping[str, Any], command: Sequence[str] | None, t0: float, workers: int
) -> dict[str, Any]:
    """The report entries of one invocation: ``provenance`` (``started``, the
    :func:`provenance` taken at the start, with the finishing time), ``wall_seconds`` since
    ``t0`` (a ``time.perf_counter()``) and ``workers``."""
    return {
        "provenance": {**started, "finished": provenance(command)["finished"]},
        "wall_seconds": time.perf_counter() - t0,
        "workers": workers,
    }


@dataclasses.dataclass(frozen=True)
class RunOptions:
    """How an experiment runs, not what it computes (the ``run_*_experiment`` functions).

    Attributes:
        only: Setting names or patterns to run (``--only``); None: every setting.
        workers: Parallel jobs (``--workers``).
        backend: ``"auto"``, ``"ray"``, ``"process"`` or ``"serial"`` (``--backend``).
        progress: Show a progress bar.
        command: The command line recorded in the provenance; None: ``sys.argv``.
    """

    only: Sequence[str] | None = None
    workers: int = 1
    backend: str = "auto"
    progress: bool = True
    command: Sequence[str] | None = None


def _run(
    jobs: list[Job], out_root: str, options: RunOptions, desc: str
) -> tuple[dict[str, dict], dict[str, str]]:
    """run_jobs, with the failures returned rather than raised."""
    try:
        return run_jobs(
            jobs,
            out_dir=os.path.join(out_root, "jobs"),
            workers=options.workers,
            backend=options.backend,
            progress=options.progress,
            desc=desc,
        ), {}
    except JobError as exc:
        return {}, exc.failures


# ---------------------------------------------------------------------------------------------
# Tables
# ---------------------------------------------------------------------------------------------


def summarise(values: Iterable[float | None]) -> dict[str, Any]:
    """``{"mean", "std" (ddof 1; 0 for one value), "n", "values"}`` of the non-None values
    (mean and std None when there are none)."""
    vals = [float(v) for v in values if v is not None]
    if not vals:
        return {"mean": None, "std": None, "n": 0, "values": []}
    arr = np.asarray(vals)
    std = float(arr.std(ddof=1)) if len(arr) > 1 else 0.0
    return {"mean": float(arr.mean()), "std": std, "n": len(vals), "values": vals}


def _group(results: Iterable[Mapping[str, Any]], *fields_: str) -> dict[tuple, list]:
    out: dict[tuple, list] = {}
    for r in results:
        out.setdefault(tuple(r[f] for f in fields_), []).append(r)
    for rs in out.values():
        rs.sort(key=lambda r: r.get("seed", 0))
    return out


def _fmt(s: Mapping[str, Any] | None, digits: int = 1) -> str:
    if not s or s.get("mean") is None:
        return "n/a"
    return f"{s['mean']:.{digits}f} +- {s['std']:.{digits}f}"


# ---------------------------------------------------------------------------------------------
# Plotting
# ---------------------------------------------------------------------------------------------


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> str:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", dpi=110)
    _pyplot().close(fig)
    return path


def _panels(n: int, ncols: int, width: float, height: float):
    """A figure with ``n`` panels in rows of at most ``ncols`` (unused panels hidden)."""
    plt = _pyplot()
    cols = min(n, ncols)
    rows = -(-n // cols)
    fig, axes = plt.subplots(
        rows, cols, figsize=(width * cols, height * rows), squeeze=False, constrained_layout=True
    )
    flat = list(axes.ravel())
    for ax in flat[n:]:
        ax.set_visible(False)
    return fig, flat[:n]


def _boxes(ax, data: list[list[float]], labels: list[str]) -> None:
    ax.boxplot(data, showmeans=True)
    ax.set_xticks(range(1, len(labels) + 1), labels, rotation=30, ha="right")
    for i, ys in enumerate(data, start=1):  # the runs themselves, jittered
        xs = i + 0.08 * np.linspace(-1, 1, len(ys)) if len(ys) > 1 else [i]
        ax.plot(xs, ys, "k.", alpha=0.5)
    ax.grid(alpha=0.3, axis="y")
