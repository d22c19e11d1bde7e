"""A table 3.3 trajectory flown open loop with computed-torque feed-forward: the rollout that
``spacebot usd rollout`` writes as a stage (:func:`simulate_reference`)."""

from __future__ import annotations

__all__ = ["simulate_reference"]


def simulate_reference(designs, task: str, duration: float, dt: float):
    """Track a table 3.3 trajectory open loop with computed-torque feed-forward.

    The torque of step k is ``tau = D udot + C u`` along the reference (eq. 3.2), at the
    step's mid-point acceleration, on :class:`~warp_spacebot.sim.SpaceRobotSim` (float64).

    Args:
        designs: Robot designs (one env each), all with the same joint count (5, 6 or 7).
        task: Table 3.3 task.
        duration: Trajectory duration [s].
        dt: Step [s].

    Returns:
        ``(q_traj, reference)``: simulated positions (T+1, N, nq) as numpy, and the
        :class:`~warp_spacebot.missions.trajectories.Trajectory`.
    """
    import numpy as np
    import torch

    from warp_spacebot.missions.trajectories import task_trajectory
    from warp_spacebot.sim import SpaceRobotSim

    nms = {d.nm for d in designs}
    if len(nms) != 1:
        raise ValueError(f"robots with joint counts {sorted(nms)}: one rollout needs one Nm")
    ref = task_trajectory(task, nms.pop(), duration=duration, dt=dt)
    sim = SpaceRobotSim(designs, dt=dt, dtype="float64")
    N = sim.num_envs
    taus = []
    for k in range(ref.num_steps):
        # mid-step reference: the RK4 step sees the torque held over [t_k, t_k+1]
        q = torch.as_tensor(np.repeat(ref.q[k][None], N, 0))
        u = torch.as_tensor(np.repeat(ref.u[k][None], N, 0))
        a = torch.as_tensor(np.repeat(0.5 * (ref.udot[k] + ref.udot[k + 1])[None], N, 0))
        taus.append(sim.inverse_dynamics(a, q, u).clone())
    sim.set_state(
        torch.as_tensor(np.repeat(ref.q[0][None], N, 0)),
        torch.as_tensor(np.repeat(ref.u[0][None], N, 0)),
    )
    q_traj, _ = sim.rollout(torch.stack(taus))
    return q_traj.cpu().numpy(), ref
