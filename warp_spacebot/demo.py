"""Dynamic coupling across base form factors (thesis figs. 4.5, 4.6): ``spacebot demo``
(options in :mod:`warp_spacebot.cli.demo`).

A batch of robots, one per form factor (3U .. 27U, table 3.4) with the same Ta-DAH arm, runs a
table 3.3 arm motion with the base free-floating (no base control). Every arm follows the same
joint trajectory (free-floating computed torque, :mod:`warp_spacebot.control`), so the base
deviations compare dynamic coupling alone. The run folder gets ``report.json`` (config and
per-robot figures), ``base_deviation.png``, ``rollout.usda`` (the robots animated in front of
the telescope hub, one row per form factor) and ``telescope.usda``, the telescope flattened
into one file that ``rollout.usda`` references by its relative name: the folder is
self-contained (copy it anywhere and it still opens and validates).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from warp_spacebot.design import FORM_FACTORS, TADAH_INNER_BP_ARM, RobotDesign
from warp_spacebot.io import atomic_path, write_json

__all__ = ["DemoConfig", "run_demo"]


@dataclass(frozen=True)
class DemoConfig:
    """Configuration of the demo.

    Attributes:
        task: Table 3.3 task: ``"grasp"``, ``"fine_manipulation"`` or ``"relocate"``.
        form_factors: Base form factors, one robot each.
        link_lengths: Arm link lengths l_1..l_Nm [m] (default: Ta-DAH inner-BP arm).
        duration: Motion duration [s] (200 steps of 0.01 s).
        dt: Integration step [s].
        dtype: Simulation dtype.
        kp: Joint tracking gain [1/s^2].
        kd: Joint rate gain [1/s].
        out: Run folder.
        usd: Write the rollout stage.
        plot: Write the deviation figure.
    """

    task: str = "grasp"
    form_factors: tuple[str, ...] = tuple(FORM_FACTORS)
    link_lengths: tuple[float, ...] = TADAH_INNER_BP_ARM
    duration: float = 2.0
    dt: float = 0.01
    dtype: str = "float64"
    kp: float = 400.0
    kd: float = 40.0
    out: str = "runs/demo"
    usd: bool = True
    plot: bool = True


def run_demo(cfg: DemoConfig, console=None) -> dict:
    """Run the demo and write its run folder; returns the report dict."""
    import torch

    from warp_spacebot.control import track_joint_trajectory
    from warp_spacebot.missions.trajectories import task_trajectory
    from warp_spacebot.sim import SpaceRobotSim

    designs = [
        RobotDesign.from_form_factor(f, link_lengths=cfg.link_lengths) for f in cfg.form_factors
    ]
    traj = task_trajectory(cfg.task, len(cfg.link_lengths), duration=cfg.duration, dt=cfg.dt)
    t0 = time.perf_counter()
    sim = SpaceRobotSim(designs, dt=cfg.dt, dtype=cfg.dtype)
    q, _ = sim.state()
    q[:, 7:] = torch.as_tensor(traj.q[0, 7:])
    P0, H0 = (x.clone() for x in sim.momentum())
    E0 = sim.kinetic_energy().clone()
    qs, us, taus = track_joint_trajectory(
        sim, traj.q[:, 7:], traj.u[:, 6:], traj.udot[:, 6:], kp=cfg.kp, kd=cfg.kd
    )
    wall = time.perf_counter() - t0
    P1, H1 = sim.momentum()

    pos_dev = (qs[:, :, :3] - qs[0, :, :3]).norm(dim=2)  # (T+1, N) [m]
    att_dev = 2 * torch.acos(qs[:, :, 6].abs().clamp(max=1.0))  # (T+1, N) [rad]
    track = (qs[:, :, 7:] - torch.as_tensor(traj.q[:, None, 7:])).abs().amax(dim=(0, 2))
    robots = []
    for e, d in enumerate(designs):
        robots.append(
            {
                "form_factor": d.form_factor,
                "base_mass_kg": d.base_mass,
                "total_mass_kg": d.total_mass,
                "max_base_position_deviation_m": float(pos_dev[:, e].max()),
                "max_base_attitude_deviation_deg": math.degrees(float(att_dev[:, e].max())),
                "final_base_position_deviation_m": float(pos_dev[-1, e]),
                "max_joint_tracking_error_rad": float(track[e]),
                "max_joint_torque_Nm": float(taus[:, e, 6:].abs().max()),
                "linear_momentum_drift_Ns": float((P1[e] - P0[e]).norm()),
                "angular_momentum_drift_Nms": float((H1[e] - H0[e]).norm()),
                "initial_kinetic_energy_J": float(E0[e]),
            }
        )
    out = Path(cfg.out)
    report = {
        "config": dataclasses.asdict(cfg),
        "steps": traj.num_steps,
        "wall_time_s": wall,
        "robots": robots,
        "files": {},
    }
    if cfg.plot:
        report["files"]["figure"] = str(
            _plot(out / "base_deviation.png", traj.t, pos_dev, att_dev, designs, cfg.task)
        )
    if cfg.usd:
        from warp_spacebot.usd import default_telescope, flatten_stage, write_rollout_stage

        # Side by side, 1.5 m apart along y: pure translations change nothing in orbit.
        q_vis = qs.clone()
        q_vis[:, :, 1] += 1.5 * torch.arange(sim.num_envs, dtype=qs.dtype)
        telescope = default_telescope()
        if telescope is not None:  # the run folder's own copy: no path into the checkout
            telescope = flatten_stage(telescope, out / "telescope.usda")
            report["files"]["telescope"] = str(telescope)
        report["files"]["rollout"] = str(
            write_rollout_stage(out / "rollout.usda", designs, q_vis, cfg.dt, telescope=telescope)
        )
    report["files"]["report"] = str(out / "report.json")
    write_json(out / "report.json", report)
    _print_table(report, console)
    return report


def _plot(path: Path, t, pos_dev, att_dev, designs, task) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 4), constrained_layout=True)
    for e, d in enumerate(designs):
        a1.plot(t, 1e3 * pos_dev[:, e].numpy(), label=d.form_factor)
        a2.plot(t, np.degrees(att_dev[:, e].numpy()), label=d.form_factor)
    a1.set(
        xlabel="time [s]",
        ylabel="base position deviation [mm]",
        title=f"free-floating base, task: {task}",
    )
    a2.set(xlabel="time [s]", ylabel="base attitude deviation [deg]")
    a1.legend(title="form factor")
    for a in (a1, a2):
        a.grid(alpha=0.3)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)
    return path


def _print_table(report: dict, console=None) -> None:
    from rich.console import Console
    from rich.table import Table

    console = console or Console()
    cfg = report["config"]
    table = Table(
        title=f"Free-floating base, task '{cfg['task']}': {report['steps']} RK4 "
        f"steps of {cfg['dt']} s ({cfg['dtype']}); max base position and "
        "attitude deviation, momentum drift"
    )
    cols = ["base", "mass kg", "dev. mm", "att. deg", "joint err rad", "|dP| Ns", "|dH| Nms"]
    for c in cols:
        table.add_column(c, justify="right")
    for r in report["robots"]:
        table.add_row(
            r["form_factor"],
            f"{r['base_mass_kg']:.1f}",
            f"{1e3 * r['max_base_position_deviation_m']:.3f}",
            f"{r['max_base_attitude_deviation_deg']:.3f}",
            f"{r['max_joint_tracking_error_rad']:.1e}",
            f"{r['linear_momentum_drift_Ns']:.1e}",
            f"{r['angular_momentum_drift_Nms']:.1e}",
        )
    console.print(table)
    console.print(
        f"wall time {report['wall_time_s']:.2f} s; files: " + ", ".join(report["files"].values())
    )
