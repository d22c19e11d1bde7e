"""A HARL run into a folder with its report: :func:`run_harl` trains, evaluates the policy and
the frozen expert on the fixed test set and writes ``report.json``, ``report.md`` and the
figures (return against morphology, figs. 6.4-6.5; the adversary's density, fig. 6.6)."""

from __future__ import annotations

import dataclasses
import os
from collections.abc import Mapping, Sequence
from typing import Any

import torch

from warp_spacebot.envs.registry import get_task
from warp_spacebot.io import atomic_path, write_json, write_text
from warp_spacebot.training.harl.config import _TINY_PPO, TINY_HARL, HarlConfig
from warp_spacebot.training.harl.env import _nominal_overrides
from warp_spacebot.training.harl.evaluation import design_outcomes, evaluate_designs, test_designs
from warp_spacebot.training.harl.loop import train_harl

__all__ = ["run_harl"]


class _Bars:
    """The progress bars of :func:`run_harl`: one over the expert's PPO iterations (while it
    trains here), then one over the outer updates, each opened when its phase starts, so its
    rate and ETA measure that phase only (a resumed run's bar starts at its updates done)."""

    def __init__(self, cfg: HarlConfig, show: bool) -> None:
        self.cfg, self.show, self.bar = cfg, show, None

    def __enter__(self) -> _Bars:
        return self

    def __exit__(self, *exc: Any) -> None:
        self._close()

    def _close(self) -> None:
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def _open(self, total: int, initial: int, desc: str, unit: str) -> None:
        from tqdm.auto import tqdm

        self._close()
        self.bar = tqdm(total=total, initial=initial, desc=desc, unit=unit,
                        disable=not self.show)  # fmt: skip

    def expert(self, it: int) -> None:
        """-1: the expert's training starts; else its iteration ``it`` is done."""
        if it < 0:
            self._open(self.cfg.expert_iterations, 0, "expert PPO iterations", "it")
        elif self.bar is not None:
            self.bar.n = it + 1
            self.bar.refresh()

    def update(self, entry: dict[str, Any]) -> None:
        """The outer updates start (``{"phase", "done"}``), or ``entry["update"]`` is done."""
        if "phase" in entry:
            self._open(
                self.cfg.system_updates,
                int(entry["done"]),
                f"{self.cfg.algo} outer updates",
                "update",
            )
        elif self.bar is not None:
            self.bar.update(entry["update"] + 1 - self.bar.n)


def run_harl(cfg: HarlConfig, out_dir: str, *, tiny: bool = False,
             max_eval_steps: int | None = None, resume: bool = True,
             show_progress: bool = True) -> dict[str, Any]:  # fmt: skip
    """Train ``cfg`` into ``out_dir`` and write ``report.json``; returns the report.

    ``out_dir`` receives ``config.json`` (resolved configs), rsl_rl's tensorboard logs and
    ``model_<it>.pt`` checkpoints, ``expert/`` (the expert's run, when trained here),
    ``adversary_<o>.pt`` (adversarial algos), ``progress_<o>.pt`` and ``history.json`` (what a
    resume reads), ``return_vs_morphology.png`` (1-D morphology:
    policy and expert from half the lower bound to 1.5x the span above the range, figs.
    6.4-6.5), ``adversary_density.png`` (1-D adversary, fig. 6.6), ``report.md`` and
    ``report.json``: the mean deterministic
    return on the fixed seeded test set of ``cfg.eval_designs`` morphologies from the range
    (sec. 6.2.2) for the policy and, where there is one, the frozen expert, with the
    per-morphology returns and the training history; on the space robot also the success rate
    on that set (``success_rate``, ``successes``, ``expert_success_rate``). An ``out_dir``
    holding an interrupted run of ``cfg`` is resumed (``resume``, see :func:`train_harl`); a
    tqdm bar counts the outer updates (``show_progress``).
    """
    if tiny:
        cfg = dataclasses.replace(cfg, ppo=dataclasses.replace(cfg.ppo, **_TINY_PPO),
                                  expert_ppo=dataclasses.replace(cfg.expert_ppo, **_TINY_PPO),
                                  **TINY_HARL)  # fmt: skip
    over = cfg.env_overrides
    with _Bars(cfg, show_progress) as bars:
        res = train_harl(
            cfg, log_dir=out_dir, progress=bars.update, resume=resume, expert_progress=bars.expert
        )
    spec = get_task(cfg.task)
    probe = spec.make_env(num_envs=1, **_nominal_overrides(over))
    steps = max_eval_steps or (50 if tiny else None)
    fail = None
    if cfg.failure_modes:
        fail = test_designs((0.0,) * probe.obs_dim, (1.0,) * probe.obs_dim, cfg.eval_designs)
        designs = probe.design[:, list(cfg.columns)].to(torch.float64).expand(cfg.eval_designs, -1)
    else:
        designs = test_designs(cfg.low, cfg.high, cfg.eval_designs)
    policy_ret, policy_ok = design_outcomes(res.runner.get_inference_policy(), cfg.task, designs,
                                            cfg.columns, failure_samples=fail, max_steps=steps,
                                            env_overrides=over)  # fmt: skip
    # success is the space robot's requirement met; the other envs have none to report
    scored = cfg.task.startswith("space-robot/")
    report: dict[str, Any] = {
        "task": cfg.task,
        "algo": cfg.algo,
        "failure_modes": cfg.failure_modes,
        "seed": cfg.seed,
        "seconds": res.seconds,
        "policy_iterations": cfg.system_updates * cfg.policy_iterations,
        "env_steps": cfg.system_updates
        * cfg.policy_iterations
        * cfg.ppo.num_envs
        * cfg.ppo.num_steps_per_env,
        "test_set": {
            "designs": designs.tolist(),
            "failure_samples": None if fail is None else fail.tolist(),
        },
        "mean_return": float(policy_ret.mean()),
        "returns": policy_ret.tolist(),
        "history": res.history,
    }
    if scored:
        report.update(success_rate=float(policy_ok.double().mean()), successes=policy_ok.tolist())
    if res.expert is not None:
        source = (cfg.expert_spec or {}).get("source")
        report["expert_source"] = (
            {"kind": "orchid", **dict(source)} if source and "orchid_run" in source
            else {"kind": "checkpoint" if cfg.expert_checkpoint else "trained",
                  "checkpoint": cfg.expert_checkpoint})  # fmt: skip
        expert = res.expert
        expert_ret, expert_ok = design_outcomes(lambda obs: expert(obs), cfg.task, designs,
                                                cfg.columns, failure_samples=fail,
                                                max_steps=steps, env_overrides=over)  # fmt: skip
        report.update(expert_mean_return=float(expert_ret.mean()),
                      expert_returns=expert_ret.tolist())  # fmt: skip
        if scored:
            report["expert_success_rate"] = float(expert_ok.double().mean())
    if len(cfg.columns) == 1 and not cfg.failure_modes:  # figs. 6.4-6.5, beyond the range too
        lo, hi = cfg.low[0], cfg.high[0]
        grid = torch.linspace(0.5 * lo, hi + 0.5 * (hi - lo), 3 if tiny else 25,
                              dtype=torch.float64)[:, None]  # fmt: skip
        sweep = {"v": grid[:, 0].tolist(), "range": [lo, hi]}
        sweep[cfg.algo] = evaluate_designs(res.runner.get_inference_policy(), cfg.task, grid,
                                           cfg.columns, max_steps=steps,
                                           env_overrides=over).tolist()  # fmt: skip
        if res.expert is not None:
            sweep["expert"] = evaluate_designs(lambda obs: res.expert(obs), cfg.task, grid,
                                               cfg.columns, max_steps=steps,
                                               env_overrides=over).tolist()  # fmt: skip
        report["sweep"] = sweep
        name = probe.design_names[cfg.columns[0]]
        _plot_sweep(os.path.join(out_dir, "return_vs_morphology.png"), sweep, name)
    dens = [h["density"] for h in res.history if "density" in h]
    if dens:
        _plot_density(os.path.join(out_dir, "adversary_density.png"), dens)
    write_json(os.path.join(out_dir, "report.json"), report)
    write_text(os.path.join(out_dir, "report.md"), _markdown(report))
    return report


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _save(fig, path: str) -> None:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")


def _plot_sweep(path: str, sweep: Mapping[str, Any], name: str) -> None:
    """Return against morphology (figs. 6.4-6.5), the training range dotted."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    for key, ys in sweep.items():
        if key not in ("v", "range"):
            ax.plot(sweep["v"], ys, marker="o", label=key)
    for x in sweep["range"]:
        ax.axvline(x, ls=":", c="k")
    ax.set(xlabel=name, ylabel="return", title="deterministic return per morphology")
    ax.legend()
    ax.grid(alpha=0.3)
    _save(fig, path)
    plt.close(fig)


def _plot_density(path: str, densities: Sequence[Mapping[str, Any]]) -> None:
    """The adversary's density after each update (fig. 6.6): lighter is older."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(6, 4), constrained_layout=True)
    k = len(densities)
    for i, d in enumerate(densities):
        ax.plot(d["v"], d["p"], c=plt.cm.Blues(0.25 + 0.75 * (i + 1) / k))
    ax.set(xlabel="morphology v", ylabel="adversary density", title="pi_delta over training")
    ax.grid(alpha=0.3)
    _save(fig, path)
    plt.close(fig)


def _markdown(rep: Mapping[str, Any]) -> str:
    """``report.md``: the run's headline numbers (the form of tables 6.2-6.4, one cell)."""
    what = "sensor failures" if rep["failure_modes"] else "morphology"
    scored = "success_rate" in rep

    def row(name: str, ret: float, ok: float | None) -> str:
        return f"| {name} | {ret:.1f} |" + (f" {ok:.2f} |" if scored else "")

    lines = [
        f"# {rep['algo']} on {rep['task']} ({what}, seed {rep['seed']})",
        "",
        f"{rep['policy_iterations']} PPO iterations, {rep['env_steps']} env steps, "
        f"{rep['seconds']:.1f} s.",
        "",
        "| policy | mean return on the test set |" + (" success rate |" if scored else ""),
        "| --- | --- |" + (" --- |" if scored else ""),
        row(rep["algo"], rep["mean_return"], rep.get("success_rate")),
    ]
    if "expert_mean_return" in rep:
        src = rep.get("expert_source") or {}
        what = (
            f" (ORCHID's {src['sub_mission']} policy, iteration {src['iteration']})"
            if src.get("kind") == "orchid"
            else ""
        )
        lines.append(
            row(f"frozen expert{what}", rep["expert_mean_return"], rep.get("expert_success_rate"))
        )
    lines += ["", f"Test set: {len(rep['returns'])} morphologies, seeded, uniform in the range."]
    return "\n".join(lines) + "\n"
