"""warp_spacebot.resolve: stored ``"module:Name"`` strings, old module names through the one
alias table (no shim module is left at an old path)."""

import importlib.util
import re
from pathlib import Path

import pytest

from warp_spacebot.resolve import ALIASES, canonical, canonical_module, resolve, split

RESULTS = Path(__file__).resolve().parents[1] / "results"


def _stored_refs() -> list[str]:
    """Every ``warp_spacebot...:Name`` string stored under ``results/``."""
    pattern = re.compile(r"warp_spacebot\.[a-z_.]+:[A-Za-z_]+")
    found = {m for f in RESULTS.rglob("*.json") for m in pattern.findall(f.read_text())}
    return sorted(found)


def test_results_hold_old_paths():
    """Guard against a vacuous pass: the run folders name a moved module."""
    assert "warp_spacebot.training.orchid_mission:MissionOrchidPPO" in _stored_refs()


@pytest.mark.parametrize("ref", _stored_refs())
def test_a_stored_path_resolves_to_the_current_object(ref):
    module, attr = split(ref)
    obj = resolve(ref)
    assert obj is getattr(importlib.import_module(module), attr)
    assert resolve(canonical(ref)) is obj
    assert canonical(ref).split(":")[0] == module


def test_old_names_map_to_the_new_modules():
    from warp_spacebot.training.orchid.mission import MissionOrchidPPO
    from warp_spacebot.training.orchid.pid_policy import PIDController

    assert resolve("warp_spacebot.training.orchid_mission:MissionOrchidPPO") is MissionOrchidPPO
    assert resolve("warp_spacebot.training.pid.PIDController") is PIDController
    assert resolve("warp_spacebot.training.pid_policy:PIDController") is PIDController
    assert canonical("warp_spacebot.training.flows:x") == "warp_spacebot.training.harl.flows:x"
    assert canonical_module("warp_spacebot.telescope.sub") == "warp_spacebot.missions.telescope.sub"
    assert canonical_module("warp_spacebot.training.harl") == "warp_spacebot.training.harl"
    # a reference of a module that did not move stays as written (both spellings)
    assert canonical("rsl_rl.models.MLPModel") == "rsl_rl.models.MLPModel"
    assert canonical("rsl_rl.models:MLPModel") == "rsl_rl.models:MLPModel"


def test_every_alias_points_to_a_module_and_leaves_no_shim():
    for old, new in ALIASES.items():
        assert importlib.util.find_spec(new) is not None, new
        assert importlib.util.find_spec(old) is None, f"shim module left at {old}"


@pytest.mark.parametrize("ref", ["", "nodots", "module:", ":Name", 42])
def test_a_malformed_reference_is_refused(ref):
    with pytest.raises(ValueError, match="is not a reference; allowed: 'module:Name'"):
        split(ref)


def test_a_missing_module_or_attribute_is_an_error():
    with pytest.raises(ImportError):
        resolve("warp_spacebot.no_such_module:X")
    with pytest.raises(AttributeError):
        resolve("warp_spacebot.resolve:no_such_name")
