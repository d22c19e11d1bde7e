"""Classic-control benchmarks with morphology parameters: cart-pole, pendulum, mountain car.

At their default configs and designs these are gymnasium 1.4's ``CartPole-v1``,
``Pendulum-v1``, ``MountainCar-v0`` and ``MountainCarContinuous-v0`` step for step (in
float64; gymnasium 1.4's equations), with the morphology as a per-env design row:

* :class:`CartPole`: ``[cart_mass [kg], pole_length [m]]``, the *full* pole length
  (gymnasium's ``length`` is half of it). The pole mass is fixed or, with
  ``pole_mass_model="same_material"``, proportional to the length (thesis sec. 6.2.1).
* :class:`Pendulum`: ``[mass [kg], length [m]]``, independently (thesis sec. 5.2.1).
* :class:`MountainCar`, :class:`MountainCarContinuous`: ``[car_mass]`` relative to
  gymnasium's car. Gymnasium has no mass; here the engine force is fixed and the engine
  acceleration is ``force * command / car_mass`` while the slope term ``-0.0025 cos(3 p)`` is
  a gravitational acceleration and does not depend on the mass, so ``car_mass = 1`` is
  gymnasium and a heavier car needs more swings.

The thesis variants (CartPole within 15 deg for up to 1000 steps, continuous force) are
named configs in :mod:`warp_spacebot.envs.registry`.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import gymnasium as gym
import numpy as np

from warp_spacebot.envs.base import BatchedEnv
from warp_spacebot.envs.config import EnvConfig
from warp_spacebot.kernels import classic as K
from warp_spacebot.validation import bound_text, check_field, in_bounds, is_finite_number

__all__ = [
    "CartPole",
    "CartPoleConfig",
    "cartpole_thesis_config",
    "cartpole_continuous_thesis_config",
    "cartpole_same_material_thesis_config",
    "Pendulum",
    "PendulumConfig",
    "MountainCar",
    "MountainCarConfig",
    "MountainCarContinuous",
    "MountainCarContinuousConfig",
]


#: Field -> kind of its physical bound (:data:`warp_spacebot.validation.BOUNDS`); the
#: classic tasks' defaults (and HARL's 0.5-10 m poles) sit far inside them.
_KINDS = {
    "gravity": "acceleration",
    "cart_mass": "mass",
    "pole_mass": "mass",
    "mass": "mass",
    "car_mass": "mass",
    "pole_length": "length",
    "length": "length",
    "x_threshold": "length",
    "tau": "time",
    "dt": "time",
    "force_mag": "force",
    "max_torque": "torque",
    "theta_threshold": "angle",
}


def _check_positive(cfg, *names: str) -> None:
    for name in names:
        v = getattr(cfg, name)
        check_field(cfg, name, is_finite_number(v) and v > 0, "a finite number > 0")
        kind = _KINDS.get(name)
        if kind is not None:
            check_field(cfg, name, in_bounds(v, kind), bound_text(kind))


def _check_finite(cfg, *names: str) -> None:
    for name in names:
        check_field(cfg, name, is_finite_number(getattr(cfg, name)), "a finite number")


def _check_bool(cfg, *names: str) -> None:
    for name in names:
        check_field(cfg, name, isinstance(getattr(cfg, name), bool), "True or False")


# ---------------------------------------------------------------------------------------------
# Cart-pole
# ---------------------------------------------------------------------------------------------

POLE_MASS_MODELS = ("fixed", "same_material")


@dataclass(frozen=True, kw_only=True)
class CartPoleConfig(EnvConfig):
    """Cart-pole; the defaults are gymnasium's ``CartPole-v1``."""

    max_episode_steps: int = 500
    """Truncation length [steps] (gymnasium's TimeLimit for v1)."""

    gravity: float = 9.8
    """Gravitational acceleration [m/s^2]."""

    cart_mass: float = 1.0
    """Default cart mass [kg] (design column 0)."""

    pole_length: float = 1.0
    """Default *full* pole length [m] (design column 1; gymnasium's ``length`` = 0.5 is half)."""

    pole_mass: float = 0.1
    """Pole mass [kg] at ``pole_length``."""

    pole_mass_model: str = "fixed"
    """``"fixed"``: the pole mass stays ``pole_mass``; ``"same_material"``: it scales with the
    length, ``pole_mass * L / pole_length`` (thesis sec. 6.2.1)."""

    force_mag: float = 10.0
    """Force [N] of a discrete push, or the force at action +-1 when ``continuous``."""

    tau: float = 0.02
    """Time step [s] (explicit Euler)."""

    x_threshold: float = 2.4
    """Cart position [m] beyond which the episode terminates."""

    theta_threshold: float = 12 * 2 * math.pi / 360
    """Pole angle [rad] from upright beyond which the episode terminates (gymnasium: 12 deg)."""

    continuous: bool = False
    """``False``: ``Discrete(2)`` actions (0 left, 1 right); ``True``: ``Box([-1], [1])``
    scaled by ``force_mag``."""

    upright_reward_only: bool = False
    """``False``: +``alive_reward`` on every step (gymnasium, including the terminating one);
    ``True``: only while ``|theta| <= theta_threshold`` after the step (thesis sec. 5.2.1)."""

    alive_reward: float = 1.0
    """Reward per step [-] (the ``alive`` term)."""

    init_range: float = 0.05
    """Every state entry starts uniform in ``[-init_range, init_range)`` [SI units]."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_positive(
            self, "gravity", "cart_mass", "pole_length", "pole_mass", "force_mag", "tau",
            "x_threshold", "theta_threshold",
        )  # fmt: skip
        _check_finite(self, "alive_reward")
        check_field(
            self,
            "init_range",
            is_finite_number(self.init_range) and self.init_range >= 0,
            "a finite number >= 0",
        )
        check_field(
            self,
            "pole_mass_model",
            self.pole_mass_model in POLE_MASS_MODELS,
            f"one of {POLE_MASS_MODELS}",
        )
        _check_bool(self, "continuous", "upright_reward_only")


#: The thesis cart-pole's angle bound [rad] (sec. 5.2.1: "remains above the cart (+-15 deg)").
_THESIS_THETA = 15 * 2 * math.pi / 360


def cartpole_thesis_config() -> CartPoleConfig:
    """ORCHID's cart-pole (sec. 5.2.1): +1 while within 15 deg, at most 1000 steps."""
    return CartPoleConfig(
        max_episode_steps=1000, theta_threshold=_THESIS_THETA, upright_reward_only=True
    )


def cartpole_continuous_thesis_config() -> CartPoleConfig:
    """The thesis cart-pole with a continuous force in [-10, 10] N (PID, Gaussian PPO)."""
    return dataclasses.replace(cartpole_thesis_config(), continuous=True)


def cartpole_same_material_thesis_config() -> CartPoleConfig:
    """HARL-A's cart-pole (sec. 6.2.1): pole mass proportional to length, designs in [0.5, 10].

    Every reset draws the cart mass and the pole length uniformly in [0.5, 10) (table 6.1,
    "Cart, Pole"); for the pole-only experiment pass ``design_low=(1.0, 0.5)`` and
    ``design_high=(1.0, 10.0)``; to choose designs yourself (an adversary), pass
    ``design_low=None, design_high=None`` and give ``reset(design=...)``.
    """
    return dataclasses.replace(
        cartpole_thesis_config(),
        pole_mass_model="same_material",
        design_low=(0.5, 0.5),
        design_high=(10.0, 10.0),
    )


class ClassicEnv(BatchedEnv):
    """The classic-control envs' common launches over :func:`warp_spacebot.kernels.classic.
    env_kernels`: a subclass names its ``kind`` and gives its constants in the order of
    :data:`~warp_spacebot.kernels.classic.CONSTANTS` (``_physics_values``, ``_task_values``)."""

    #: The kernels' env kind (a key of :data:`warp_spacebot.kernels.classic.CONSTANTS`).
    kind = ""

    def _physics_values(self) -> tuple:
        """The ``physics`` constants of :data:`~warp_spacebot.kernels.classic.CONSTANTS`
        (each subclass gives its own)."""
        raise NotImplementedError(f"{type(self).__name__} gives no physics constants")

    def _task_values(self) -> tuple:
        """The ``task`` constants of :data:`~warp_spacebot.kernels.classic.CONSTANTS` (each
        subclass gives its own)."""
        raise NotImplementedError(f"{type(self).__name__} gives no task constants")

    def _physics_args(self) -> list:
        # built once (the config is frozen), not on every differentiable transition
        return [self._physics]

    def _build_launches(self) -> None:
        self._physics = K.constants(self.kind, "physics", self.dtype, *self._physics_values())
        self._transition_kernel, step, observe = K.env_kernels(self.kind, self.dtype)
        self._observe_kernel = observe  # also the differentiable observation's
        task = K.constants(self.kind, "task", self.dtype, *self._task_values())
        self._step_cmd = self._record(
            step,
            [self._action_wp, self._design_wp, *self._physics_args(), task],
            [self._state_wp, self._obs_wp, self._reward_wp, self._terminated_wp, self._terms_wp],
        )
        self._observe_cmd = self._record(observe, [self._state_wp], [self._obs_wp])


class CartPole(ClassicEnv):
    """Batched cart-pole (gymnasium ``CartPole-v1`` at the default config and design).

    State ``[x [m], x_dot [m/s], theta [rad], theta_dot [rad/s]]`` (``theta = 0`` upright,
    positive clockwise as in gymnasium); observation = state as float32; design
    ``[cart_mass [kg], pole_length [m]]``. Terminates when ``|x| > x_threshold`` or
    ``|theta| > theta_threshold``.
    """

    cfg_class = CartPoleConfig
    kind = "cartpole"
    state_names = ("x", "x_dot", "theta", "theta_dot")
    design_names = ("cart_mass", "pole_length")
    observation_names = state_names
    reward_terms = ("alive",)

    def __init__(self, cfg: CartPoleConfig | None = None) -> None:
        super().__init__(CartPoleConfig() if cfg is None else cfg)

    def _make_spaces(self):
        c = self.cfg
        high = np.array([c.x_threshold * 2, np.inf, c.theta_threshold * 2, np.inf], np.float32)
        obs = gym.spaces.Box(-high, high, dtype=np.float32)
        if c.continuous:
            return obs, gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        return obs, gym.spaces.Discrete(2)

    def default_design(self):
        """``(cart_mass [kg], pole_length [m])`` from the config."""
        return (self.cfg.cart_mass, self.cfg.pole_length)

    def initial_state_bounds(self):
        """Every state entry in ``[-init_range, init_range)``."""
        r = self.cfg.init_range
        return (-r,) * 4, (r,) * 4

    def _physics_values(self) -> tuple:
        c = self.cfg
        density = c.pole_mass / c.pole_length  # linear density [kg/m] for "same_material"
        same = c.pole_mass_model == "same_material"
        return (c.gravity, c.force_mag, c.tau, c.pole_mass, density, same, c.continuous)

    def _task_values(self) -> tuple:
        c = self.cfg
        return (c.x_threshold, c.theta_threshold, c.upright_reward_only, c.alive_reward)


# ---------------------------------------------------------------------------------------------
# Pendulum
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class PendulumConfig(EnvConfig):
    """Pendulum swing-up; the defaults are gymnasium's ``Pendulum-v1``."""

    max_episode_steps: int = 200
    """Truncation length [steps]."""

    gravity: float = 10.0
    """Gravitational acceleration [m/s^2]."""

    mass: float = 1.0
    """Default rod mass [kg] (design column 0)."""

    length: float = 1.0
    """Default rod length [m] (design column 1)."""

    dt: float = 0.05
    """Time step [s]."""

    max_speed: float = 8.0
    """Angular-rate clip [rad/s]."""

    max_torque: float = 2.0
    """Torque clip [N m]; also the action-space bound."""

    angle_cost: float = 1.0
    """Weight [1/rad^2] of the squared wrapped angle in the cost."""

    velocity_cost: float = 0.1
    """Weight [s^2/rad^2] of the squared rate in the cost."""

    torque_cost: float = 0.001
    """Weight [1/(N m)^2] of the squared torque in the cost."""

    init_theta: float = math.pi
    """Initial angle uniform in ``[-init_theta, init_theta)`` [rad]."""

    init_theta_dot: float = 1.0
    """Initial rate uniform in ``[-init_theta_dot, init_theta_dot)`` [rad/s]."""

    float32_torque_term: bool = True
    """Compute the torque term ``3 u / (m l^2)`` in float32 in :meth:`~BatchedEnv.step`, as
    gymnasium does under NumPy 2 (exact agreement); ``transition`` never rounds."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_positive(self, "gravity", "mass", "length", "dt", "max_speed", "max_torque")
        _check_finite(self, "angle_cost", "velocity_cost", "torque_cost")
        for name in ("init_theta", "init_theta_dot"):
            v = getattr(self, name)
            check_field(self, name, is_finite_number(v) and v >= 0, "a finite number >= 0")
        _check_bool(self, "float32_torque_term")


class Pendulum(ClassicEnv):
    """Batched pendulum (gymnasium ``Pendulum-v1`` at the default config and design).

    State ``[theta [rad], theta_dot [rad/s]]`` (0 upright); observation
    ``[cos theta, sin theta, theta_dot]``; action ``[torque [N m]]`` clipped to
    ``max_torque``; design ``[mass [kg], length [m]]``. Reward ``-(angle_cost nrm(theta)^2 +
    velocity_cost theta_dot^2 + torque_cost u^2)`` on the state before the step; never
    terminates.
    """

    cfg_class = PendulumConfig
    kind = "pendulum"
    state_names = ("theta", "theta_dot")
    design_names = ("mass", "length")
    observation_names = ("cos_theta", "sin_theta", "theta_dot")
    reward_terms = ("angle", "velocity", "torque")

    def __init__(self, cfg: PendulumConfig | None = None) -> None:
        super().__init__(PendulumConfig() if cfg is None else cfg)

    def _make_spaces(self):
        c = self.cfg
        high = np.array([1.0, 1.0, c.max_speed], np.float32)
        return (
            gym.spaces.Box(-high, high, dtype=np.float32),
            gym.spaces.Box(-c.max_torque, c.max_torque, shape=(1,), dtype=np.float32),
        )

    def default_design(self):
        """``(mass [kg], length [m])`` from the config."""
        return (self.cfg.mass, self.cfg.length)

    def initial_state_bounds(self):
        """Uniform in ``[-init_theta, init_theta) x [-init_theta_dot, init_theta_dot)``."""
        c = self.cfg
        return (-c.init_theta, -c.init_theta_dot), (c.init_theta, c.init_theta_dot)

    def _physics_values(self) -> tuple:
        c = self.cfg
        return (c.gravity, c.dt, c.max_speed, c.max_torque)

    def _task_values(self) -> tuple:
        c = self.cfg
        return (c.float32_torque_term, -c.angle_cost, -c.velocity_cost, -c.torque_cost)


# ---------------------------------------------------------------------------------------------
# Mountain car
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True, kw_only=True)
class MountainCarConfig(EnvConfig):
    """Mountain car; the defaults are gymnasium's ``MountainCar-v0`` (discrete actions).

    Positions and velocities are in gymnasium's track units (position along the track,
    velocity per step); ``car_mass`` is relative to gymnasium's car.
    """

    max_episode_steps: int = 200
    """Truncation length [steps]."""

    continuous: bool = False
    """``False``: ``Discrete(3)`` (0 left, 1 none, 2 right); ``True``: ``Box([-1], [1])``."""

    car_mass: float = 1.0
    """Default car mass relative to gymnasium's car [-] (design column 0)."""

    force: float = 0.001
    """Engine force [track units/step^2 at car_mass 1]: gymnasium's ``force`` (discrete) or
    ``power`` (continuous)."""

    gravity: float = 0.0025
    """Slope pull ``gravity * cos(3 p)`` [track units/step^2], independent of the mass."""

    min_position: float = -1.2
    """Left end of the track (an inelastic wall)."""

    max_position: float = 0.6
    """Right end of the track."""

    max_speed: float = 0.07
    """Velocity clip [track units/step]."""

    goal_position: float = 0.5
    """The episode terminates at ``position >= goal_position`` ..."""

    goal_velocity: float = 0.0
    """... with ``velocity >= goal_velocity``."""

    goal_reward: float = 0.0
    """Reward on the terminating step (the ``goal`` term)."""

    action_cost: float = 0.0
    """Weight of the squared unclipped action, subtracted every step (the ``action`` term)."""

    step_reward: float = -1.0
    """Reward added every step (the ``step`` term)."""

    init_low: float = -0.6
    """Initial position uniform in ``[init_low, init_high)``; the velocity starts at 0."""

    init_high: float = -0.4
    """See ``init_low``."""

    float32_state: bool = False
    """Round the state to float32 after every :meth:`~BatchedEnv.step`, as gymnasium's
    MountainCarContinuous stores it; ``transition`` never rounds."""

    def __post_init__(self) -> None:
        super().__post_init__()
        _check_positive(self, "car_mass", "force", "max_speed")
        _check_finite(
            self, "gravity", "min_position", "max_position", "goal_position", "goal_velocity",
            "goal_reward", "action_cost", "step_reward", "init_low", "init_high",
        )  # fmt: skip
        check_field(
            self, "max_position", self.max_position > self.min_position,
            f"greater than min_position={self.min_position!r}",
        )  # fmt: skip
        check_field(
            self,
            "init_high",
            self.min_position <= self.init_low <= self.init_high <= self.max_position,
            f"init_low <= init_high inside [{self.min_position}, {self.max_position}]",
        )
        _check_bool(self, "continuous", "float32_state")
        check_field(
            self,
            "float32_state",
            self.continuous or not self.float32_state,
            "False unless continuous=True (gymnasium's MountainCarContinuous storage)",
        )


@dataclass(frozen=True, kw_only=True)
class MountainCarContinuousConfig(MountainCarConfig):
    """Gymnasium's ``MountainCarContinuous-v0`` defaults (see :class:`MountainCarConfig`)."""

    max_episode_steps: int = 999
    continuous: bool = True
    force: float = 0.0015
    goal_position: float = 0.45
    goal_reward: float = 100.0
    action_cost: float = 0.1
    step_reward: float = 0.0
    float32_state: bool = True


class MountainCar(ClassicEnv):
    """Batched mountain car (gymnasium ``MountainCar-v0`` at the default config and design).

    State = observation ``[position, velocity]``; design ``[car_mass]``. Reward terms:
    ``goal`` (on termination), ``action`` (``-action_cost a^2``), ``step`` (constant).
    """

    cfg_class = MountainCarConfig
    kind = "mountain_car"
    state_names = ("position", "velocity")
    design_names = ("car_mass",)
    observation_names = state_names
    reward_terms = ("goal", "action", "step")
    termination_is_success = True  # the episode terminates at the goal

    def __init__(self, cfg: MountainCarConfig | None = None) -> None:
        super().__init__(self.cfg_class() if cfg is None else cfg)

    def _make_spaces(self):
        c = self.cfg
        obs = gym.spaces.Box(
            np.array([c.min_position, -c.max_speed], np.float32),
            np.array([c.max_position, c.max_speed], np.float32),
            dtype=np.float32,
        )
        if c.continuous:
            return obs, gym.spaces.Box(-1.0, 1.0, shape=(1,), dtype=np.float32)
        return obs, gym.spaces.Discrete(3)

    def default_design(self):
        """``(car_mass,)`` from the config."""
        return (self.cfg.car_mass,)

    def initial_state_bounds(self):
        """Position in ``[init_low, init_high)``, velocity 0."""
        return (self.cfg.init_low, 0.0), (self.cfg.init_high, 0.0)

    def _physics_values(self) -> tuple:
        c = self.cfg
        return (c.force, c.gravity, c.min_position, c.max_position, c.max_speed, c.continuous)

    def _task_values(self) -> tuple:
        c = self.cfg
        rewards = (c.goal_reward, -c.action_cost, c.step_reward)
        return (c.float32_state, c.goal_position, c.goal_velocity, *rewards)


class MountainCarContinuous(MountainCar):
    """Batched ``MountainCarContinuous-v0`` (:class:`MountainCar` with its continuous config)."""

    cfg_class = MountainCarContinuousConfig
