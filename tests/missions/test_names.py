"""warp_spacebot.missions.names: the one conversion between mission keys and task names."""

import pytest

from warp_spacebot.missions import MISSION_NAMES, build_missions
from warp_spacebot.missions.names import (
    MISSION_TASK_NAMES,
    is_mission,
    mission_key,
    mission_name,
)


@pytest.mark.parametrize("given", ["inner-bp", "inner_bp", "Inner BP", " INNER-bp "])
def test_either_spelling_gives_both(given):
    assert mission_key(given) == "inner_bp"
    assert mission_name(given) == "inner-bp"
    assert is_mission(given)


def test_the_names_are_the_mission_data_and_the_cli_choices():
    assert MISSION_NAMES == tuple(build_missions())
    assert MISSION_TASK_NAMES == ("inner-bp", "outer-bp", "pm")
    from warp_spacebot.cli.common import MISSIONS  # a light module keeps a copy

    assert MISSIONS == MISSION_TASK_NAMES


@pytest.mark.parametrize("bad", ["mars", "", None, 3, "inner"])
def test_an_unknown_mission_is_a_clear_error(bad):
    assert not is_mission(bad)
    with pytest.raises(
        ValueError,
        match=r"mission=.* is not a thesis mission; allowed: "
        r"inner-bp, outer-bp, pm",
    ):
        mission_key(bad)
    with pytest.raises(ValueError, match="not a thesis mission"):
        mission_name(bad)
