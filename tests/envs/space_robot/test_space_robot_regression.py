"""Regression of the space robot's step on every registered space-robot task (the 12
sub-missions and their ``-arm`` variants), with a tolerance where the CPU's floating-point
path can differ.

Each case builds an env, draws seeded random actions (some outside [-1, 1], so the clipping
runs), steps, moves every robot's moving element onto its target and steps once more (the
requirement, the grasp's latch), and records everything the env hands out: the observation
groups, rewards, per-term logs, terminations, truncations, events, the target group and the
differentiable (taped) observation. Cases: the registry defaults (float64, relative
observation, progress reward), the thesis's settings (thesis observation and reward, torque
mode) and a float32 pair.

Why a tolerance, not a byte digest: the same code gives other last bits on another CPU of our
kind. Measured: on an AVX2-only AMD EPYC host, the pm/relocate-payload default case's bytes
differed from the recording made on an AVX-512 host (25 of 26 matched), from vectorised
math kernels that the libraries pick by instruction set. So every float stream is reduced to
two weighted sums (fixed, seeded weights per element, so a change of any one element moves
them) and its scale (the sum of magnitudes), compared with a relative tolerance of that
scale; integer streams (terminations, truncations, events) are compared exactly. The
tolerance is measured per case when recording: ``SENSITIVITY_MARGIN`` times the largest
relative move that a rounding-size change of the actions (``PERTURBATION[dtype]``) makes,
and at least ``RTOL[dtype]``. Measured: 32 of the 36 float64 cases stay at
the floor, the BP thesis relocates get 3e-8, and the PM thesis relocate-payload and
fine-manipulation cases (torque mode, the heavy payload on a light arm) move a 1e-14 change
of the actions to 4e-6 and 2e-6 of scale in 14 steps, so they get 4e-4 and 2e-4; the float32
pair gets 1e-3. A change of behaviour moves a stream by far more than the
tolerance (``test_the_comparison_sees_a_small_change`` checks that a 1e-7 relative change of
a single element is caught at the floor).

Re-recorded once since the byte digests: a step that meets the requirement while colliding
is a collision (issue 27 item 4). Four cases changed (pm/fine-manipulation default and the
three relocate-payload thesis cases, whose forced on-target step collides), and in them only
the events, the success / collision logs, the completion reward and the reward; every
observation stream and every other case stayed identical.

To re-record after an intended change:
``python tests/envs/space_robot/test_space_robot_regression.py``
rewrites ``space_robot_regression.json`` beside this file (CPU, Warp's CPU build).
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import torch

from warp_spacebot.envs.registry import make, names
from warp_spacebot.envs.space_robot import THESIS_SETTINGS

SPACE_TASKS = [n for n in names() if n.startswith("space-robot/")]
VARIANTS = {
    "default": {},
    "thesis": THESIS_SETTINGS,
    "float32": {"dtype": "float32"},
}
CASES = [(t, "default") for t in SPACE_TASKS] + [(t, "thesis") for t in SPACE_TASKS]
CASES += [("space-robot/inner-bp/grasp", "float32"), ("space-robot/pm/relocate", "float32")]
NUM_ENVS, STEPS = 3, 12
RECORDING = Path(__file__).with_name("space_robot_regression.json")

#: The least relative tolerance of a float stream's weighted sums (a fraction of its scale).
RTOL = {"float64": 1e-9, "float32": 1e-4}
#: The relative change of the actions whose effect sizes a case's tolerance: rounding-sized
#: (a few ulps of the dtype), the size of what another CPU's math kernels change.
PERTURBATION = {"float64": 1e-14, "float32": 1e-6}
#: How many times the measured effect of ``PERTURBATION`` a case tolerates.
SENSITIVITY_MARGIN = 100.0


def _flat(x: Any) -> np.ndarray:
    if isinstance(x, torch.Tensor):
        x = x.detach().cpu().numpy()
    return np.asarray(x).reshape(-1)


def _collect(streams: dict[str, list[np.ndarray]], prefix: str, x: Any) -> None:
    if isinstance(x, dict):
        for k in sorted(x):
            _collect(streams, f"{prefix}/{k}", x[k])
    else:
        streams.setdefault(prefix, []).append(_flat(x))


def _step(env, streams, a: torch.Tensor) -> None:
    obs, rew, term, trunc, ex = env.step(a)
    log = {k: float(v) for k, v in ex["log"].items()}
    for name, x in (("obs", obs), ("reward", rew), ("terminated", term), ("truncated", trunc)):
        _collect(streams, name, x)
    _collect(streams, "events", ex["events"])
    _collect(streams, "log", log)
    _collect(streams, "target", env.target_observation())


def _weights(n: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).uniform(0.5, 1.5, n)


def summarize(streams: dict[str, list[np.ndarray]]) -> dict[str, Any]:
    """``{stream: [w1 . x, w2 . x, sum |x|]}`` for float streams, ``{stream: [ints]}`` for
    integer and boolean ones (module docstring)."""
    out: dict[str, Any] = {}
    for name, parts in streams.items():
        x = np.concatenate(parts)
        if x.dtype.kind in "biu":
            out[name] = x.astype(np.int64).tolist()
        else:
            x = x.astype(np.float64)
            out[name] = [
                float(_weights(x.size, 1) @ x),
                float(_weights(x.size, 2) @ x),
                float(np.abs(x).sum()),
            ]
    return out


def _dtype(variant: str) -> str:
    return "float32" if variant == "float32" else "float64"


def record(task: str, variant: str, perturbation: float = 0.0) -> dict[str, Any]:
    """The case's summary (module docstring); ``perturbation`` scales the actions by
    ``1 + perturbation`` (the tolerance's measurement)."""
    env = make(task, num_envs=NUM_ENVS, seed=5, **VARIANTS[variant])
    streams: dict[str, list[np.ndarray]] = {}
    obs, _ = env.reset()
    _collect(streams, "reset", obs)
    gen = torch.Generator().manual_seed(9)
    for _ in range(STEPS):
        a = torch.rand(NUM_ENVS, env.nv, generator=gen, dtype=torch.float64) * 2.4 - 1.2
        _step(env, streams, a * (1.0 + perturbation))
    state = env.state
    diff_obs = env.differentiable_observation(state, context=env.step_context())
    _collect(streams, "differentiable_obs", diff_obs)
    # every moving element onto its target (the base translated): requirement and latch
    s = state.clone()
    s[:, :3] += env.target_observation()[:, :3].double()
    env.set_state(s)
    _step(env, streams, torch.zeros(NUM_ENVS, env.nv, dtype=torch.float64))
    _step(env, streams, torch.zeros(NUM_ENVS, env.nv, dtype=torch.float64))
    return summarize(streams)


def mismatches(got: dict[str, Any], want: dict[str, Any], rtol: float) -> list[str]:
    """The streams of ``got`` that differ from ``want`` (names, with the values)."""
    bad = [f"{k}: missing or extra" for k in sorted(set(got) ^ set(want))]
    for k in sorted(set(got) & set(want)):
        g, w = got[k], want[k]
        if len(w) != 3 or any(isinstance(v, int) for v in w):
            if g != w:
                bad.append(f"{k}: {g} != {w}")
            continue
        scale = max(abs(w[2]), abs(g[2]), 1e-300)
        nan = [np.isnan(v) for v in (*g, *w)]
        if any(nan):
            if g[:2] != w[:2] and not (all(nan[:2]) and all(nan[3:5])):
                bad.append(f"{k}: {g} != {w}")
        elif any(abs(a - b) > rtol * scale for a, b in zip(g, w)):
            bad.append(f"{k}: {g} != {w} (tolerance {rtol:g} x {scale:.6g})")
    return bad


def sensitivity(got: dict[str, Any], want: dict[str, Any]) -> float:
    """The largest relative move of a float stream between two summaries (0 if none)."""
    worst = 0.0
    for k, w in want.items():
        if len(w) == 3 and not any(isinstance(v, int) for v in w):
            scale = max(abs(w[2]), 1e-300)
            worst = max(worst, max(abs(a - b) for a, b in zip(got[k], w)) / scale)
    return worst


def tolerance(task: str, variant: str, summary: dict[str, Any]) -> float:
    """The case's relative tolerance (module docstring)."""
    dtype = _dtype(variant)
    moved = sensitivity(record(task, variant, PERTURBATION[dtype]), summary)
    return max(RTOL[dtype], SENSITIVITY_MARGIN * moved)


def _dumps(table: dict[str, Any]) -> str:
    """The recording as JSON with one line per stream (readable diffs on a re-record)."""
    cases = []
    for case in sorted(table):
        rec = table[case]
        streams = ",\n".join(
            f"   {json.dumps(k)}: {json.dumps(v)}" for k, v in sorted(rec["streams"].items())
        )
        cases.append(
            f' {json.dumps(case)}: {{\n  "rtol": {json.dumps(rec["rtol"])},\n'
            f'  "streams": {{\n{streams}\n  }}\n }}'
        )
    return "{\n" + ",\n".join(cases) + "\n}\n"


def _recorded() -> dict[str, Any]:
    return json.loads(RECORDING.read_text())


@pytest.mark.parametrize(("task", "variant"), CASES)
def test_step_matches_the_recording(task, variant):
    want = _recorded()[f"{task}|{variant}"]
    bad = mismatches(record(task, variant), want["streams"], want["rtol"])
    assert not bad, "\n".join(bad)


def test_the_comparison_sees_a_small_change():
    """A 1e-7 relative change of one element of a float stream (below float32's tolerance,
    above float64's) and a flipped event are both caught; the recording itself matches."""
    want = _recorded()["space-robot/inner-bp/grasp|default"]["streams"]
    assert mismatches(want, want, RTOL["float64"]) == []
    rng = np.random.default_rng(0)
    x = rng.normal(size=300)
    base = summarize({"s": [x]})
    y = x.copy()
    y[137] += 1e-7 * np.abs(x).sum()
    assert mismatches(summarize({"s": [y]}), base, RTOL["float64"])
    assert not mismatches(summarize({"s": [y]}), base, RTOL["float32"])
    events = {k: v for k, v in want.items() if k == "events"}
    flipped = {"events": list(events["events"])}
    flipped["events"][0] = 1 - flipped["events"][0]
    assert mismatches(flipped, events, RTOL["float64"])


def test_every_case_is_recorded_with_a_tolerance_that_can_fail():
    rec = _recorded()
    assert sorted(rec) == sorted(f"{t}|{v}" for t, v in CASES)
    assert all(RTOL[_dtype(k.split("|")[1])] <= c["rtol"] < 1e-2 for k, c in rec.items())


if __name__ == "__main__":
    table = {}
    for t, v in CASES:
        summary = record(t, v)
        table[f"{t}|{v}"] = {"rtol": tolerance(t, v, summary), "streams": summary}
    tmp = RECORDING.with_suffix(".json.tmp")
    tmp.write_text(_dumps(table))
    os.replace(tmp, RECORDING)
    for k, case in table.items():
        print(f"{k}: rtol {case['rtol']:.3g}")
