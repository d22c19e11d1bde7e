"""Shared objects of the kernel gradient tests: one 5-joint float64 simulator and env.

Both use the generated articulation module the rest of the suite builds (Nm = 5, float64,
CRBA), so no kernel here compiles a module of its own beyond the test files' few.
"""

import pytest
import warp as wp

from warp_spacebot.design import RobotDesign
from warp_spacebot.envs.space_robot import SpaceRobotConfig, SpaceRobotEnv
from warp_spacebot.sim import SpaceRobotSim

NM = 5
LENGTHS = (0.0, 0.1, 0.15, 0.2, 0.03)


@pytest.fixture(scope="session")
def sim() -> SpaceRobotSim:
    """Three float64 robots: a 3U base, a 24U base with a 13.2 kg payload, a custom base."""
    designs = [
        RobotDesign.from_form_factor("3U", link_lengths=LENGTHS),
        RobotDesign.from_form_factor("24U", link_lengths=LENGTHS).with_payload(
            13.2, (0.4, 0.35, 0.2)
        ),
        RobotDesign(base_dims=(0.25, 0.15, 0.35), base_mass=20.0, link_lengths=LENGTHS),
    ]
    return SpaceRobotSim(designs, dtype="float64")


@pytest.fixture(scope="session")
def env() -> SpaceRobotEnv:
    """The default space-robot env (float64, 5 joints), for its task and actuator constants."""
    e = SpaceRobotEnv(SpaceRobotConfig(num_envs=2))
    assert e.nm == NM and e.dtype == wp.float64
    return e
