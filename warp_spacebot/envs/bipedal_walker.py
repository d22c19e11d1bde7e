"""BipedalWalker with per-env leg morphology (thesis ch. 6, sec. 6.2.1, table 6.1).

Gymnasium 1.4's Box2D ``BipedalWalker`` builds its two legs (an upper and a lower segment
each) from module constants inside ``reset``. Here the legs are rebuilt at every reset from a
morphology, in our own code:

* :class:`MorphologyBipedalWalker`: a ``gymnasium.Env`` subclass of gymnasium's walker whose
  ``reset`` creates each leg segment with its own length and width (scale factors of
  gymnasium's segment, ``1.0`` everywhere is gymnasium's walker exactly, step for step) and
  raises the hull so that the longer leg starts at the same height above the ground as
  gymnasium's.
* :class:`BipedalWalkerEnv`: N walkers behind the package's
  :class:`~warp_spacebot.envs.base.BatchedEnv` interface (torch tensors, a design row per env,
  failure masks, no autoreset), run through a gymnasium ``SyncVectorEnv`` of
  :class:`MorphologyBipedalWalker` with autoreset disabled.
* :data:`MORPHOLOGY_RANGES` and :func:`morphology`: the HARL experiments' ranges (table 6.1)
  as ``(columns, low, high)`` for the 1-D ("whole") and 8-D ("individual") morphology.

Design columns (all dimensionless scale factors, > 0, nominal 1.0)::

    0 left_upper_length   1 left_upper_width   2 left_lower_length   3 left_lower_width
    4 right_upper_length  5 right_upper_width  6 right_lower_length  7 right_lower_width
    8 leg_scale

"left" is gymnasium's first leg (``i = -1``: joints 0 and 1, observations 4-8), "right" its
second (``i = +1``: joints 2 and 3, observations 9-13); the walker is planar, so the names only
tell the two legs apart. Segment ``k``'s effective scale is ``design[k] * design[8]``: the
8-D ("individual") experiments vary columns 0-7 with ``leg_scale = 1``, the 1-D ("whole")
experiments vary ``leg_scale`` alone with the 8 per-segment scales at 1, which scales both
legs as a whole (every length and width by the same factor). Gymnasium's segments are
``34/30 m`` long; the upper is ``8/30 m`` wide, the lower ``0.8 * 8/30 m``. The density stays
gymnasium's (1 kg/m^2), so a segment's mass follows its area (the same material, as the
thesis's cart-pole pole); motor torques and speeds, the hull, the lidar and the reward are
gymnasium's.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from Box2D.b2 import fixtureDef, polygonShape, rayCastCallback, revoluteJointDef
from gymnasium.envs.box2d import bipedal_walker as _bw
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.config import EnvConfig
from warp_spacebot.validation import check_field

__all__ = [
    "DESIGN_NAMES",
    "SEGMENT_NAMES",
    "MORPHOLOGY_RANGES",
    "morphology",
    "leg_scales",
    "MorphologyBipedalWalker",
    "BipedalWalkerConfig",
    "BipedalWalkerEnv",
    "bipedal_walker_thesis_config",
]

#: The 8 per-segment scale columns, in design order: leg x segment x (length, width).
SEGMENT_NAMES: tuple[str, ...] = tuple(
    f"{leg}_{seg}_{dim}"
    for leg in ("left", "right")
    for seg in ("upper", "lower")
    for dim in ("length", "width")
)

#: All design columns: the 8 segment scales, then ``leg_scale`` (multiplies all 8).
DESIGN_NAMES: tuple[str, ...] = (*SEGMENT_NAMES, "leg_scale")

#: Table 6.1's training ranges of the leg scale factors, the same for the 1-D and 8-D setups.
MORPHOLOGY_RANGES: dict[str, tuple[float, float]] = {
    "A": (1.0, 1.25),
    "B": (0.75, 1.0),
    "C": (0.75, 1.25),
}

_LEG_SCALE_COLUMN = len(SEGMENT_NAMES)  # 8


def morphology(
    dim: int, range_name: str
) -> tuple[tuple[int, ...], tuple[float, ...], tuple[float, ...]]:
    """The design columns and bounds of a HARL BipedalWalker experiment (table 6.1).

    Args:
        dim: 1 ("whole": column 8, ``leg_scale``, scales both legs as a whole) or 8
            ("individual": columns 0-7, each segment's length and width on its own).
        range_name: ``"A"`` ([1, 1.25]), ``"B"`` ([0.75, 1]) or ``"C"`` ([0.75, 1.25]).

    Returns:
        ``(columns, low, high)``: design column indices of :class:`BipedalWalkerEnv` and the
        per-column lower and upper scale bounds [-], ``dim`` entries each; the other columns
        stay at their nominal 1.0.

    """
    if range_name not in MORPHOLOGY_RANGES:
        raise ValueError(
            f"range_name={range_name!r} is invalid; allowed: {tuple(MORPHOLOGY_RANGES)}"
        )
    lo, hi = MORPHOLOGY_RANGES[range_name]
    if not isinstance(dim, (int, np.integer)) or isinstance(dim, bool) or dim not in (1, 8):
        raise ValueError(f"dim={dim!r} is invalid; allowed: 1 (whole legs) or 8 (per segment)")
    dim = int(dim)
    columns = (_LEG_SCALE_COLUMN,) if dim == 1 else tuple(range(len(SEGMENT_NAMES)))
    return columns, (lo,) * dim, (hi,) * dim


def leg_scales(design: Any) -> np.ndarray:
    """Effective per-segment scales ``design[..., :8] * design[..., 8:9]``, float64.

    Args:
        design: ``(..., 9)`` design rows (columns :data:`DESIGN_NAMES`).

    Returns:
        ``(..., 8)`` scale factors [-] in :data:`SEGMENT_NAMES` order.

    """
    d = np.asarray(design, dtype=np.float64)
    if d.shape[-1:] != (len(DESIGN_NAMES),):
        raise ValueError(
            f"design must have {len(DESIGN_NAMES)} columns {DESIGN_NAMES}, got shape {d.shape}"
        )
    return d[..., :_LEG_SCALE_COLUMN] * d[..., _LEG_SCALE_COLUMN:]


def _check_scales(scales: Any, names: Sequence[str], what: str) -> np.ndarray:
    """``scales`` as a float64 array, ``ValueError`` naming the first non-finite or <= 0 one."""
    s = np.asarray(scales, dtype=np.float64)
    if s.shape != (len(names),):
        raise ValueError(f"{what} must have shape ({len(names)},) {tuple(names)}, got {s.shape}")
    bad = ~(np.isfinite(s) & (s > 0))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{what} {names[k]!r} got {float(s[k])!r}; allowed: finite values > 0")
    return s


class _LidarCallback(rayCastCallback):
    """Gymnasium's lidar callback (defined inside its ``reset``): the closest ground hit."""

    def ReportFixture(self, fixture, point, normal, fraction):  # noqa: N802 (Box2D's name)
        if (fixture.filterData.categoryBits & 1) == 0:
            return -1
        self.p2 = point
        self.fraction = fraction
        return fraction


class MorphologyBipedalWalker(_bw.BipedalWalker):
    """Gymnasium's ``BipedalWalker`` with its legs rebuilt from :attr:`morphology` at reset.

    Everything but the legs is gymnasium's (terrain, hull, motors, lidar, observation,
    reward, termination); use it like gymnasium's env (``reset`` / ``step``, no time limit:
    wrap it in ``TimeLimit(max_episode_steps=1600)`` for ``BipedalWalker-v3``'s).

    Geometry for segment scales ``(Lu, Wu, Ll, Wl)`` of a leg (gymnasium's ``LEG_H = 34/30 m``,
    ``LEG_W = 8/30 m``): upper box ``Wu LEG_W x Lu LEG_H``, lower box ``0.8 Wl LEG_W x Ll
    LEG_H``, the hip at gymnasium's hull anchor, the knee at the segments' ends. The hull
    starts ``max over legs of (Lu + Ll) LEG_H`` above the start pad (gymnasium: ``2 LEG_H``), and
    each segment is placed with gymnasium's offsets, so the longer leg starts exactly where
    gymnasium's legs start relative to the ground and a shorter one hangs above it.

    Args:
        morphology: ``(8,)`` segment scales [-] in :data:`SEGMENT_NAMES` order (default all
            1: gymnasium's walker); can be changed later with :attr:`morphology` or passed as
            ``reset(options={"morphology": ...})``, and takes effect at the next reset.
        render_mode: As gymnasium's.
        hardcore: As gymnasium's (stumps, stairs and pits).

    """

    def __init__(
        self,
        morphology: Any = None,
        render_mode: str | None = None,
        hardcore: bool = False,
    ) -> None:
        super().__init__(render_mode=render_mode, hardcore=hardcore)
        self.morphology = np.ones(len(SEGMENT_NAMES)) if morphology is None else morphology

    @property
    def morphology(self) -> np.ndarray:
        """``(8,)`` float64 segment scales [-] used by the next reset (a copy)."""
        return self._morphology.copy()

    @morphology.setter
    def morphology(self, value: Any) -> None:
        self._morphology = _check_scales(value, SEGMENT_NAMES, "morphology")

    def leg_dimensions(self) -> np.ndarray:
        """Leg segment sizes the next reset builds, ``(2, 2, 2)`` [m].

        Axes: (left, right) x (upper, lower) x (length, width).
        """
        s = self._morphology.reshape(2, 2, 2)
        base = np.array([[_bw.LEG_H, _bw.LEG_W], [_bw.LEG_H, 0.8 * _bw.LEG_W]])
        return s * base

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Gymnasium's reset with the legs of :attr:`morphology`.

        The random draws (terrain, clouds, initial push) are gymnasium's, in its order.
        ``options["morphology"]`` sets :attr:`morphology` first.
        """
        if options is not None and "morphology" in options:
            self.morphology = options["morphology"]
        gym.Env.reset(self, seed=seed)  # seeds np_random, as gymnasium's reset does first
        self._destroy()
        self.world.contactListener_bug_workaround = _bw.ContactDetector(self)
        self.world.contactListener = self.world.contactListener_bug_workaround
        self.game_over = False
        self.prev_shaping = None
        self.scroll = 0.0
        self.lidar_render = 0

        self._generate_terrain(self.hardcore)
        self._generate_clouds()

        dims = self.leg_dimensions()
        # gymnasium: init_y = TERRAIN_HEIGHT + 2 * LEG_H, the two segments' lengths; the
        # longer leg keeps that relation (a shorter one starts above the ground)
        init_x = _bw.TERRAIN_STEP * _bw.TERRAIN_STARTPAD / 2
        init_y = _bw.TERRAIN_HEIGHT + max(dims[k, 0, 0] + dims[k, 1, 0] for k in range(2))
        self.hull = self.world.CreateDynamicBody(position=(init_x, init_y), fixtures=_bw.HULL_FD)
        self.hull.color1 = (127, 51, 229)
        self.hull.color2 = (76, 76, 127)
        self.hull.ApplyForceToCenter(
            (self.np_random.uniform(-_bw.INITIAL_RANDOM, _bw.INITIAL_RANDOM), 0), True
        )
        self._build_legs(init_x, init_y, dims)

        self.drawlist = self.terrain + self.legs + [self.hull]
        self.lidar = [_LidarCallback() for _ in range(10)]
        if self.render_mode == "human":
            self.render()
        return self.step(np.array([0, 0, 0, 0]))[0], {}

    def _build_legs(self, init_x: float, init_y: float, dims: np.ndarray) -> None:
        """Gymnasium's leg construction with per-segment ``dims`` [m] (see :meth:`reset`)."""
        self.legs = []
        self.joints = []
        for k, i in enumerate((-1, +1)):
            (h_up, w_up), (h_lo, w_lo) = dims[k]
            color1 = (153 - i * 25, 76 - i * 25, 127 - i * 25)
            color2 = (102 - i * 25, 51 - i * 25, 76 - i * 25)
            # gymnasium places the upper segment's top at init_y - LEG_DOWN, 16/30 m above its
            # hip anchor at init_y + LEG_DOWN (the joints close the gap within a few steps):
            # kept as is, so that scale 1 is gymnasium's walker exactly
            leg = self.world.CreateDynamicBody(
                position=(init_x, init_y - h_up / 2 - _bw.LEG_DOWN),
                angle=(i * 0.05),
                fixtures=self._segment_fixture(_bw.LEG_FD, w_up, h_up),
            )
            leg.color1, leg.color2 = color1, color2
            rjd = revoluteJointDef(
                bodyA=self.hull,
                bodyB=leg,
                localAnchorA=(0, _bw.LEG_DOWN),
                localAnchorB=(0, h_up / 2),
                enableMotor=True,
                enableLimit=True,
                maxMotorTorque=_bw.MOTORS_TORQUE,
                motorSpeed=i,
                lowerAngle=-0.8,
                upperAngle=1.1,
            )
            self.legs.append(leg)
            self.joints.append(self.world.CreateJoint(rjd))

            lower = self.world.CreateDynamicBody(
                position=(init_x, init_y - (h_up + h_lo / 2) - _bw.LEG_DOWN),
                angle=(i * 0.05),
                fixtures=self._segment_fixture(_bw.LOWER_FD, w_lo, h_lo),
            )
            lower.color1, lower.color2 = color1, color2
            rjd = revoluteJointDef(
                bodyA=leg,
                bodyB=lower,
                localAnchorA=(0, -h_up / 2),
                localAnchorB=(0, h_lo / 2),
                enableMotor=True,
                enableLimit=True,
                maxMotorTorque=_bw.MOTORS_TORQUE,
                motorSpeed=1,
                lowerAngle=-1.6,
                upperAngle=-0.1,
            )
            lower.ground_contact = False
            self.legs.append(lower)
            self.joints.append(self.world.CreateJoint(rjd))

    @staticmethod
    def _segment_fixture(like: fixtureDef, width: float, length: float) -> fixtureDef:
        """A box fixture ``width x length`` [m] with ``like``'s material and collision filter."""
        return fixtureDef(
            shape=polygonShape(box=(width / 2, length / 2)),
            density=like.density,
            friction=like.friction,
            restitution=like.restitution,
            categoryBits=like.filter.categoryBits,
            maskBits=like.filter.maskBits,
        )


class _TerminationInInfo(gym.Wrapper):
    """Reports ``terminated`` as ``info["terminated"]`` and never to the vector env.

    ``SyncVectorEnv`` with autoreset disabled refuses to step a sub-env that reported done
    until it is reset, while :class:`~warp_spacebot.envs.base.BatchedEnv` lets every env be
    stepped on past its end (roll-outs step all envs until the last one finishes; the walker
    then keeps its game-over state, as gymnasium's env does when stepped on).
    """

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        if terminated:
            info = {**info, "terminated": True}
        return obs, reward, False, truncated, info


# ---------------------------------------------------------------------------------------------
# The batched env
# ---------------------------------------------------------------------------------------------

_OBS_NAMES: tuple[str, ...] = (
    "hull_angle",
    "hull_angular_velocity",
    "velocity_x",
    "velocity_y",
    *(
        f"{leg}_{name}"
        for leg in ("left", "right")
        for name in ("hip_angle", "hip_speed", "knee_angle", "knee_speed", "ground_contact")
    ),
    *(f"lidar_{k}" for k in range(10)),
)

#: Gymnasium's torque cost per unit |action| and joint (``0.00035 * MOTORS_TORQUE``).
_TORQUE_COST = 0.00035 * _bw.MOTORS_TORQUE
_FALL_REWARD = -100.0


@dataclass(frozen=True, kw_only=True)
class BipedalWalkerConfig(EnvConfig):
    """The BipedalWalker task: gymnasium's ``BipedalWalker-v3`` at the nominal design.

    ``design_low``/``design_high`` (9 entries each, columns :data:`DESIGN_NAMES`) draw each
    env's leg scales uniformly at every reset (HARL's uniform morphology sampling).
    """

    max_episode_steps: int = 1600
    """Truncation length [steps] (gymnasium's ``BipedalWalker-v3``: 1600; the thesis's HARL
    runs: 250, :func:`bipedal_walker_thesis_config`)."""

    hardcore: bool = False
    """Gymnasium's hardcore terrain (stumps, stairs, pits)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        check_field(self, "hardcore", isinstance(self.hardcore, bool), "True or False")


def bipedal_walker_thesis_config() -> BipedalWalkerConfig:
    """Sec. 6.2.1: "travel as far as it can in 250 time steps" (gymnasium's reward)."""
    return BipedalWalkerConfig(max_episode_steps=250)


class BipedalWalkerEnv(BatchedEnv):
    """N Box2D walkers, each with its own legs, behind the :class:`BatchedEnv` interface.

    The walkers are :class:`MorphologyBipedalWalker` instances in a gymnasium
    ``SyncVectorEnv`` (autoreset disabled); ``reset(env_ids, design=...)`` rebuilds the
    selected walkers' legs from their design rows (:data:`DESIGN_NAMES`, effective segment
    scales :func:`leg_scales`) and restarts them; nothing resets on its own. A design set with
    :meth:`set_design` outside a reset takes effect at that env's next reset (the Box2D legs
    are built at reset).

    * Observations: gymnasium's 24 float32 entries (:attr:`observation_names`); ``"policy"``
      has the failed entries zeroed, ``"critic"`` is complete.
    * Actions: ``(N, 4)`` hip/knee motor commands in [-1, 1], passed to gymnasium as float32.
    * Reward: gymnasium's, as float32; logged as ``progress`` (forward shaping, hull-angle
      shaping and the -100 fall) and ``torque`` (``-0.028 sum |a|``, 0 on a fall step, where
      gymnasium replaces the reward by -100).
    * ``terminated``: gymnasium's (hull touches the ground, walker leaves the terrain);
      ``truncated`` at ``cfg.max_episode_steps``.
    * :attr:`state`: the hull's ``(x, y, angle, vx, vy, omega)`` [m, rad, m/s, rad/s], read
      from Box2D; it cannot be set (:meth:`set_state`) and there is no differentiable
      :meth:`transition` (Box2D is neither replayable from that state nor differentiable).
    * Env ``i``'s walker is seeded with ``seed + i`` on the first reset after
      :meth:`seed` (gymnasium's vector convention); later resets continue its ``np_random``
      (terrain and initial push), so ``num_envs=1, seed=s`` reproduces
      ``gym.make("BipedalWalker-v3").reset(seed=s)``.
    """

    cfg_class = BipedalWalkerConfig
    state_names = (
        "hull_x", "hull_y", "hull_angle", "hull_vx", "hull_vy", "hull_angular_velocity"
    )  # fmt: skip
    design_names = DESIGN_NAMES
    observation_names = _OBS_NAMES
    reward_terms = ("progress", "torque")

    def __init__(self, cfg: BipedalWalkerConfig) -> None:
        if not isinstance(cfg, BipedalWalkerConfig):
            raise TypeError(
                f"BipedalWalkerEnv needs a BipedalWalkerConfig, got {type(cfg).__name__}"
            )
        hardcore = cfg.hardcore
        self.vector_env = SyncVectorEnv(
            [lambda: _TerminationInInfo(MorphologyBipedalWalker(hardcore=hardcore))] * cfg.num_envs,
            copy=False,
            autoreset_mode=AutoresetMode.DISABLED,
        )
        self._walkers: list[MorphologyBipedalWalker] = [e.unwrapped for e in self.vector_env.envs]
        self._seed_base = cfg.seed
        self._reseed = np.ones(cfg.num_envs, dtype=bool)
        super().__init__(cfg)  # ends with seed(cfg.seed) and reset()

    # ------------------------------------------------------------------ BatchedEnv hooks

    def _make_spaces(self):
        """Gymnasium's spaces: ``Box(24,)`` observations and ``Box(4,)`` actions, float32."""
        return (self.vector_env.single_observation_space, self.vector_env.single_action_space)

    def default_design(self):
        """All scales 1.0: gymnasium's walker."""
        return (1.0,) * len(DESIGN_NAMES)

    def initial_state_bounds(self):
        """Unused (zeros): the initial state is gymnasium's, see :meth:`reset`."""
        zeros = (0.0,) * len(self.state_names)
        return zeros, zeros

    def _build_launches(self) -> None:
        """Bind the host views of the buffers (no Warp launches: Box2D does the physics)."""
        self._host_views()

    def _observe(self) -> None:
        """Nothing: ``_obs`` is written by every reset and step of the vector env."""

    def _validate_design(self, design: torch.Tensor) -> None:
        """The base check (finite, > 0, naming the column) plus the effective scales."""
        super()._validate_design(design)
        eff = leg_scales(design.detach().cpu().numpy())
        bad = ~(np.isfinite(eff) & (eff > 0))
        if bad.any():  # only by overflow/underflow of the product
            row, col = (int(i) for i in np.argwhere(bad)[0])
            raise ValueError(
                f"BipedalWalkerEnv design column {SEGMENT_NAMES[col]!r} times 'leg_scale' is "
                f"{float(eff[row, col])!r} in row {row}; allowed: finite values > 0"
            )

    def seed(self, seed: int) -> None:
        """Re-seed the design and failure RNG streams, and walker ``i`` with ``seed + i``.

        The walkers are seeded at their next reset.
        """
        super().seed(seed)
        self._seed_base = int(seed)
        self._reseed[:] = True

    def _sample_initial_state(self) -> None:
        """Rebuild and restart the masked walkers with their current design rows."""
        mask = self._mask.cpu().numpy().astype(bool)
        if not mask.any():
            return
        scales = leg_scales(self._design.cpu().numpy())
        self.vector_env.set_attr("morphology", [row for row in scales])
        seeds = [
            self._seed_base + i if (mask[i] and self._reseed[i]) else None
            for i in range(self.num_envs)
        ]
        self._reseed[mask] = False
        obs, _ = self.vector_env.reset(seed=seeds, options={"reset_mask": mask})
        self._obs.copy_(torch.from_numpy(obs))
        self._terminated[torch.from_numpy(mask).to(self.device)] = False

    def _host_views(self) -> None:
        """Bind NumPy views of the CPU buffers once.

        Per-step torch round trips would cost about as much as the copies themselves on a
        walker's ~100 us step; on other devices ``_np`` is None and torch copies are used.
        """
        self._np = None
        if torch.device(self.device).type == "cpu":
            self._np = {name: getattr(self, f"_{name}").numpy()
                        for name in ("action", "obs", "reward", "terminated", "terms")}  # fmt: skip
        self._actions32 = np.zeros((self.num_envs, self.num_actions), np.float32)
        self._term_np = np.zeros(self.num_envs, dtype=bool)

    def _advance(self) -> None:
        v = self._np
        a = self._actions32  # gymnasium's action dtype
        if v is not None:
            np.copyto(a, v["action"], casting="same_kind")
        else:
            a[:] = self._action.to(torch.float32).cpu().numpy()
        obs, rew, _, _, info = self.vector_env.step(a)
        term = self._term_np
        term[:] = False
        if "terminated" in info:
            term[info["_terminated"]] = True
        cost = np.minimum(np.abs(a, dtype=np.float64), 1.0).sum(axis=1)
        cost *= -_TORQUE_COST
        cost[term & (rew == _FALL_REWARD)] = 0.0  # gymnasium overwrites the reward on a fall
        terms = np.stack([rew - cost, cost], axis=1)
        if v is not None:
            v["obs"][:] = obs
            v["reward"][:] = rew
            v["terminated"][:] = term
            v["terms"][:] = terms
        else:
            self._obs.copy_(torch.from_numpy(obs))
            self._reward.copy_(torch.from_numpy(rew))
            self._terminated.copy_(torch.from_numpy(term))
            self._terms.copy_(torch.from_numpy(terms))

    # ------------------------------------------------------------------ public API

    @property
    def walkers(self) -> tuple[MorphologyBipedalWalker, ...]:
        """The N Box2D walkers (the vector env's unwrapped sub-envs), for inspection."""
        return tuple(self._walkers)

    @property
    def state(self) -> torch.Tensor:
        """``(N, 6)`` hull ``(x, y, angle, vx, vy, omega)`` [m, rad, m/s, rad/s], env dtype."""
        rows = []
        for w in self._walkers:
            h = w.hull
            rows.append((h.position[0], h.position[1], h.angle, h.linearVelocity[0],
                         h.linearVelocity[1], h.angularVelocity))  # fmt: skip
        return torch.tensor(rows, dtype=self.torch_dtype, device=self.device)

    def set_state(self, states: Any, env_ids=None) -> None:
        """Not available: a Box2D world cannot be restored from the hull state."""
        raise NotImplementedError(
            "BipedalWalkerEnv.set_state: the Box2D walker's state (all bodies, contacts, "
            "terrain) cannot be set from a state row; use reset(env_ids, design=...)"
        )

    def transition(self, state, action, design):
        """Not available: Box2D is not differentiable."""
        raise NotImplementedError(
            "BipedalWalkerEnv.transition: Box2D physics has no differentiable transition"
        )

    def close(self) -> None:
        """Close the vector env (and its Box2D worlds)."""
        self.vector_env.close()
