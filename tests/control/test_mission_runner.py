"""warp_spacebot.control.mission_runner.MissionRunner: a whole mission's sub-missions flown in
order with hard gating, the state carried from one sub-mission's env to the next."""

import pytest
import torch

from warp_spacebot.control.mission_runner import MissionRunner
from warp_spacebot.envs.space_robot import SUB_MISSION_KEYS

pytestmark = pytest.mark.usefixtures("one_torch_thread")  # tests/conftest.py


def _zero_policy(nv):
    return lambda obs: torch.zeros(obs["policy"].shape[0], nv)


def test_mission_runner_hard_gating():
    nv = 11
    runner = MissionRunner(
        "inner-bp", [_zero_policy(nv)] * 4, num_envs=3, max_episode_steps=5, check_feasibility=False
    )
    report = runner.run()
    scores = report.scores()
    assert list(scores) == list(SUB_MISSION_KEYS)
    for s in scores.values():
        assert s["avg"] <= s["max"] and s["success_rate"] == 0.0
        assert abs(s["avg"]) < 1.0  # zero action: no progress, no effort, no collision
        assert s["end_causes"] == {"time_limit": 1.0}
    print(report.table())
    # state carried: the grasp env started where the relocate env ended
    reloc, grasp = runner.envs["relocate"], runner.envs["grasp"]
    assert torch.allclose(grasp.state[:, :3], reloc.state[:, :3], atol=0.05)
    with pytest.raises(ValueError, match="missing"):
        MissionRunner("pm", {"relocate": _zero_policy(nv)}, num_envs=1)
