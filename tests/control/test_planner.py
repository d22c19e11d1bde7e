"""Route planning (warp_spacebot.control.planner.plan_route) as the oracle uses it: every
robot's route is planned with that robot's own design row."""

import torch

from warp_spacebot.envs.space_robot import SpaceRobotEnv


def test_oracle_plans_each_route_for_the_robot_flying_it(monkeypatch):
    """A whole mission's relocation with the payload starts at the transport satellite and is
    routed round the hub; the oracle plans every robot's route with that robot's own design
    row (an ORCHID design set at reset is not the config's nominal robot: planned with the
    nominal body, the route ended in a collision on two of three PM ORCHID robots)."""
    from warp_spacebot.control import oracle as control
    from warp_spacebot.control.mission_runner import mission_configs

    env = SpaceRobotEnv(mission_configs("pm", 2)["relocate-payload"])
    rows = env.design
    rows[1, env.design_names.index("l2")] += 0.2
    rows[1, env.design_names.index("dx")] = 0.6
    env.reset(design=rows)
    seen = {}

    def spy(env_, *args, design=None, **kw):
        seen[len(seen)] = design.clone()
        return []

    monkeypatch.setattr(control, "plan_route", spy)
    control.Oracle(env)(None)
    assert len(seen) == 2
    for i in (0, 1):
        assert torch.equal(seen[i], env.design[i])
    assert not torch.equal(seen[0], seen[1])
