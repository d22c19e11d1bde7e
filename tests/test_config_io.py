"""warp_spacebot.config_io: configs to JSON and back, in the format older runs wrote."""

import dataclasses
import json
from collections.abc import Mapping

import numpy as np
import pytest

from warp_spacebot.config_io import from_jsonable, json_default, json_default_repr, to_jsonable
from warp_spacebot.envs.registry import get_task, names


def _jsonable_before(x):
    """``to_jsonable`` (once ``training.ppo.jsonable``) as it was when the run configs on disk
    were written."""
    if dataclasses.is_dataclass(x) and not isinstance(x, type):
        return {f.name: _jsonable_before(getattr(x, f.name)) for f in dataclasses.fields(x)}
    if isinstance(x, Mapping):
        return {str(k): _jsonable_before(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable_before(v) for v in x]
    if isinstance(x, type):
        return f"{x.__module__}:{x.__qualname__}"
    return x if isinstance(x, (str, int, float, bool, type(None))) else repr(x)


def _training_configs():
    from warp_spacebot.training.harl import harl_config
    from warp_spacebot.training.orchid import orchid_config
    from warp_spacebot.training.ppo import PPOConfig

    return [
        PPOConfig(),
        orchid_config("CartPole-Thesis-v0", "quick"),
        harl_config(task="CartPoleSameMaterial-Thesis-v0", columns=(1,), low=(0.5,), high=(10.0,)),
    ]


def test_to_jsonable_writes_what_older_runs_wrote():
    """The run-config hash is over this output: any change would refuse older run folders."""
    configs = [get_task(n).make_env_cfg() for n in names()] + _training_configs()
    for cfg in configs:
        assert to_jsonable(cfg) == _jsonable_before(cfg), type(cfg).__name__
    odd = {"a": (1, 2.5, None), 3: [np.float32(1.5), np.int64(2)], "cls": dict}
    assert to_jsonable(odd) == _jsonable_before(odd)


@pytest.mark.parametrize("name", names())
def test_env_configs_round_trip_through_json(name):
    cfg = get_task(name).make_env_cfg()
    data = json.loads(json.dumps(to_jsonable(cfg)))
    assert from_jsonable(type(cfg), data) == cfg


def test_from_jsonable_types_fields_by_their_hints():
    from warp_spacebot.envs.config import EnvConfig, FailureConfig

    cfg = from_jsonable(
        EnvConfig, {"design_low": [1, 2], "design_high": [3, 4], "failure": {"probability": 0}}
    )
    assert cfg.design_low == (1.0, 2.0) and isinstance(cfg.design_low[0], float)
    assert isinstance(cfg.failure, FailureConfig) and cfg.failure.probability == 0.0
    assert from_jsonable(tuple[float, ...] | None, [1, 2]) == (1.0, 2.0)
    assert from_jsonable(float | None, None) is None
    assert from_jsonable(bool, True) is True


def test_from_jsonable_names_an_unknown_field():
    from warp_spacebot.envs.config import EnvConfig

    with pytest.raises(ValueError, match="EnvConfig.*not_a_field"):
        from_jsonable(EnvConfig, {"not_a_field": 1})


def test_json_defaults():
    assert json.loads(
        json.dumps({"x": np.arange(2), "y": np.float32(0.5)}, default=json_default)
    ) == {"x": [0, 1], "y": 0.5}
    with pytest.raises(TypeError, match="object is not JSON serialisable"):
        json.dumps(object(), default=json_default)
    assert json.dumps(object, default=json_default_repr) == json.dumps(repr(object))
