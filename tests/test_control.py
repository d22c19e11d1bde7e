"""The oracle (:mod:`warp_spacebot.control`) where its time is tightest: the PM sub-assembly
carried to the back plane, whose approach lies across the line from the base to the robot's
centre of mass (thrust there turns the robot; the base torque must cancel it)."""

import dataclasses

from warp_spacebot.control import Oracle, OracleGains
from warp_spacebot.envs.factory import make
from warp_spacebot.envs.rollout import rollout, summarize


def _fly(gains: OracleGains) -> dict:
    env = make("space-robot/pm/relocate-payload", num_envs=16, seed=7)
    return summarize(rollout(env, Oracle(env, gains)))


def test_the_oracle_relocates_the_pm_sub_assembly_in_time():
    """At least 15 of 16 within the episode and none colliding, on a seed where holding only
    half of the base torque for that thrust (the earlier gain) ran 3 of 16 out of time."""
    s = _fly(OracleGains())
    print(s)
    assert s["success_rate"] >= 15 / 16
    assert s["end_causes"].get("collision", 0.0) == 0.0
    half = _fly(dataclasses.replace(OracleGains(), cross_fraction=0.5))
    print(half)
    assert half["end_causes"].get("time_limit", 0.0) > s["end_causes"].get("time_limit", 0.0)
