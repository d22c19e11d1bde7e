"""The HARL experiment's jobs (sec. 6.2), their plan and the experiment run.

:func:`expert_job` trains the frozen expert one task's runs share, :func:`harl_job` is one
(setting, algo, seed) run of :func:`~warp_spacebot.training.harl.run_harl`; :func:`plan_harl`
lists them and :func:`run_harl_experiment` runs (or resumes) them, experts first, into an
experiment folder and writes the report.
"""

from __future__ import annotations

import dataclasses
import os
import time
from collections.abc import Mapping, Sequence
from typing import Any

from warp_spacebot.config_io import to_jsonable
from warp_spacebot.io import write_json, write_text
from warp_spacebot.training.experiments.common import (
    _PACKAGE,
    ExperimentFolderError,
    RunOptions,
    _console_log,
    _fingerprint,
    _run,
    _run_dir,
    _slug,
    _tiny_ppo,
    _torch_one_thread,
    load_results,
    provenance,
    run_entries,
    run_file,
    select,
    start_experiment,
)
from warp_spacebot.training.experiments.harl_config import (
    QUICK_HARL_SETTINGS,
    HarlExperimentConfig,
    HarlSetting,
    harl_setting_names,
    harl_settings,
    orchid_runs_by_mission,
)
from warp_spacebot.training.experiments.harl_report import (
    aggregate_harl,
    harl_markdown,
    plot_harl,
)
from warp_spacebot.training.harl import expert_ppo_config
from warp_spacebot.training.parallel import Job

__all__ = [
    "expert_job",
    "harl_job",
    "plan_harl",
    "run_harl_experiment",
]


def _harl_cfg(
    setting: Mapping[str, Any],
    algo: str,
    seed: int,
    preset: str,
    tiny: bool,
    overrides: Mapping[str, Any],
    expert_checkpoint: str | None = None,
):
    """The run's :class:`HarlConfig`. ``tiny`` is applied here (not through ``run_harl``'s
    flag) so that a shared expert is trained with exactly the config its runs load it with."""
    from warp_spacebot.training.harl import TINY_HARL, harl_config

    over = {k: (tuple(v) if isinstance(v, list) else v) for k, v in setting.items()}
    task = over.pop("task")
    cfg = harl_config(task, algo, preset, seed=seed, **{**dict(overrides), **over})
    if tiny:
        cfg = dataclasses.replace(
            cfg, ppo=_tiny_ppo(cfg.ppo), expert_ppo=_tiny_ppo(cfg.expert_ppo), **TINY_HARL
        )
    if expert_checkpoint is not None:
        cfg = dataclasses.replace(cfg, expert_checkpoint=expert_checkpoint)
    return cfg


def _latest_checkpoint(folder: str) -> str:
    """The newest intact ``model_<it>.pt`` of ``folder`` (broken ones skipped)."""
    from warp_spacebot.training.checkpoint import CheckpointError, latest_intact

    found = latest_intact(folder)
    if found is None:
        raise CheckpointError(f"no intact model_<it>.pt in {folder}")
    return str(found)


def expert_job(
    *,
    task: str,
    setting: Mapping[str, Any],
    preset: str,
    tiny: bool,
    overrides: Mapping[str, Any],
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """Train the frozen expert of ``task`` at its nominal design (seed 0, shared by all runs).

    Returns:
        ``{experiment: "harl-expert", task, run, checkpoint (relative to out_root), seconds}``.
    """
    import time

    from warp_spacebot.training.harl import train_expert

    _torch_one_thread()
    cfg = _harl_cfg(setting, "harl", 0, preset, tiny, overrides)
    run_dir = _run_dir(out_root, key)
    t0 = time.perf_counter()
    with _console_log(run_dir):  # a killed expert job resumes from its newest checkpoint
        train_expert(
            cfg.task,
            expert_ppo_config(cfg),
            cfg.expert_iterations,
            log_dir=run_dir,
            env_overrides=cfg.env_overrides,
            resume=True,
        )
    ckpt = _latest_checkpoint(run_dir)
    return {
        "experiment": "harl-expert",
        "task": task,
        "run": key,
        "checkpoint": os.path.relpath(ckpt, out_root),
        "seconds": time.perf_counter() - t0,
    }


def harl_job(
    *,
    setting: str,
    label: str,
    table: str,
    overrides_setting: Mapping[str, Any],
    algo: str,
    seed: int,
    preset: str,
    tiny: bool,
    overrides: Mapping[str, Any],
    expert_key: str | None,
    out_root: str,
    key: str,
) -> dict[str, Any]:
    """One :func:`~warp_spacebot.training.harl.run_harl` into ``out_root/runs/key``, with the
    shared expert of the finished job ``expert_key`` (its ``jobs/<expert_key>.json`` names the
    checkpoint), or none.

    Returns:
        ``{experiment: "harl", setting, label, table, algo, seed, task, run, mean_return,
        returns, expert_mean_return (None without an expert), success_rate and
        expert_success_rate (the space robot's test-set success rates; None elsewhere or
        without an expert), sweep (1-D only), history, seconds, env_steps}``.
    """
    from warp_spacebot.training.harl import run_harl

    _torch_one_thread()
    ckpt = None
    if expert_key is not None:
        from warp_spacebot.training.parallel import read_result

        path = os.path.join(out_root, "jobs", f"{expert_key}.json")
        expert, why = read_result(path)
        if expert is None:  # run_jobs ran (or reran) the expert job just before
            raise ExperimentFolderError(
                f"expert result {path!r} is {why or 'missing'}; allowed: the result of the "
                "finished expert job"
            )
        # checked again as read: a hand-edited result must not point outside --out
        ckpt = run_file(out_root, expert.get("checkpoint"), expert_key, f"{path}: checkpoint")
    cfg = _harl_cfg(overrides_setting, algo, seed, preset, tiny, overrides, ckpt)
    run_dir = _run_dir(out_root, key)
    with _console_log(run_dir):  # run_jobs' bar is the experiment's progress
        rep = run_harl(cfg, run_dir, max_eval_steps=50 if tiny else None, show_progress=False)
    return {
        "experiment": "harl",
        "setting": setting,
        "label": label,
        "table": table,
        "algo": algo,
        "seed": seed,
        "task": cfg.task,
        "run": key,
        "mean_return": float(rep["mean_return"]),
        "returns": rep["returns"],
        "expert_mean_return": rep.get("expert_mean_return"),
        "success_rate": rep.get("success_rate"),
        "expert_success_rate": rep.get("expert_success_rate"),
        "sweep": rep.get("sweep"),
        "expert_source": _portable(rep.get("expert_source")),
        "history": rep["history"],
        "seconds": float(rep["seconds"]),
        "env_steps": int(rep["env_steps"]),
    }


def _portable(source: Mapping[str, Any] | None) -> dict[str, Any] | None:
    """An expert source with its paths relative to the working directory where they lie below
    it: job results are committed (``results/``), and an absolute path names one machine."""
    if source is None:
        return None
    out = dict(source)
    for k in ("orchid_run", "checkpoint"):
        v = out.get(k)
        if isinstance(v, str) and os.path.isabs(v):
            rel = os.path.relpath(v)
            out[k] = v if rel.startswith("..") else rel
    return out


def _uses_expert(algo: str) -> bool:
    from warp_spacebot.training.harl import ALGOS

    return ALGOS[algo][0]


def _expert_identity(setting: HarlSetting, cfg: HarlExperimentConfig) -> tuple[str, dict]:
    """Key and kwargs of the expert a setting's runs share (one per task and budget)."""
    hc = _harl_cfg(setting.overrides, "harl", 0, cfg.preset, cfg.tiny, cfg.overrides)
    ident = {
        "task": hc.task,
        "expert_ppo": to_jsonable(expert_ppo_config(hc)),
        "expert_iterations": hc.expert_iterations,
        "env_overrides": to_jsonable(getattr(hc, "env_overrides", None)),
    }
    return f"expert.{_slug(hc.task)}.{_fingerprint(ident)}", ident


def plan_harl(
    cfg: HarlExperimentConfig, out_root: str, only: Sequence[str] | None = None
) -> tuple[list[Job], list[Job], dict[str, str]]:
    """``(expert jobs, run jobs, skipped)`` of the HARL experiment.

    ``only`` (see :func:`select`) chooses among ``"<setting>.<algo>"``; without it the quick
    preset runs :data:`QUICK_HARL_SETTINGS` (and, with ``cfg.orchid_runs``, the space-robot
    settings of their missions), the thesis preset every available setting. A run job's
    ``expert_key`` names the expert job it needs (run first).
    """
    out_root = os.path.abspath(out_root)
    names = harl_setting_names()
    if not only and cfg.preset == "quick":
        # with ORCHID runs given, their missions' table 6.5 settings are what was asked for
        missions = orchid_runs_by_mission(cfg.orchid_runs)
        names = [
            n
            for n in names
            if n in QUICK_HARL_SETTINGS or any(n.startswith(f"space-{m}-") for m in missions)
        ]
    ids = [f"{n}.{a}" for n in names for a in cfg.algos]
    chosen = select(ids, only) if only else ids
    settings, skipped = harl_settings(
        cfg.preset, {i.rsplit(".", 1)[0] for i in chosen}, cfg.orchid_runs
    )
    chosen = [i for i in chosen if i.rsplit(".", 1)[0] in settings]
    experts: dict[str, Job] = {}
    runs: list[Job] = []
    for seed in range(cfg.seeds):
        for sid in chosen:
            name, algo = sid.rsplit(".", 1)
            st = settings[name]
            ekey = None
            if _uses_expert(algo) and "expert_checkpoint" not in st.overrides:
                ekey, ident = _expert_identity(st, cfg)
                experts.setdefault(
                    ekey,
                    Job(
                        ekey,
                        f"{_PACKAGE}:expert_job",
                        {
                            "task": ident["task"],
                            "setting": dict(st.overrides),
                            "preset": cfg.preset,
                            "tiny": cfg.tiny,
                            "overrides": dict(cfg.overrides),
                            "out_root": out_root,
                            "key": ekey,
                        },
                    ),
                )
            key = f"{sid}.s{seed}"
            runs.append(
                Job(
                    key,
                    f"{_PACKAGE}:harl_job",
                    {
                        "setting": name,
                        "label": st.label,
                        "table": st.table,
                        "overrides_setting": dict(st.overrides),
                        "algo": algo,
                        "seed": seed,
                        "preset": cfg.preset,
                        "tiny": cfg.tiny,
                        "overrides": dict(cfg.overrides),
                        "expert_key": ekey,
                        "out_root": out_root,
                        "key": key,
                    },
                )
            )
    return list(experts.values()), runs, skipped


def run_harl_experiment(
    cfg: HarlExperimentConfig,
    out_root: str,
    options: RunOptions | None = None,
) -> dict[str, Any]:
    """Run (or resume) the HARL experiment into ``out_root`` and write its report.

    Experts first (one per task and budget), then every (setting, algo, seed) run.

    Returns:
        The report (:func:`aggregate_harl` of every finished run in the folder) with
        ``"skipped"``, ``"failures"``, ``"provenance"`` (:func:`provenance`;
        ``options.command``: the command line as a list, default ``sys.argv``),
        ``"wall_seconds"`` of this invocation and ``"workers"``.
    """
    options = options or RunOptions()
    t0 = time.perf_counter()
    prov = provenance(options.command)  # the code that runs is the checkout's at the start
    experts, runs, skipped = plan_harl(cfg, out_root, options.only)  # bad --only: nothing written
    start_experiment(out_root, "harl", cfg, [*experts, *runs], skipped)
    _, failures = _run(experts, out_root, options, "harl experts")
    ready = []
    for job in runs:  # the runs whose expert finished (its result is on disk)
        ekey = job.kwargs["expert_key"]
        if ekey in failures:
            failures.setdefault(job.key, f"its expert {ekey} failed")
            continue
        ready.append(job)
    _, more = _run(ready, out_root, options, "harl runs")
    failures.update(more)
    report = aggregate_harl(load_results(out_root, "harl"))
    report.update(config=to_jsonable(cfg), skipped=skipped, failures=failures)
    report.update(run_entries(prov, options.command, t0, options.workers))
    report["figures"] = plot_harl(load_results(out_root, "harl"), out_root)
    write_json(os.path.join(out_root, "report.json"), report)
    write_text(os.path.join(out_root, "report.md"), harl_markdown(report))
    return report
