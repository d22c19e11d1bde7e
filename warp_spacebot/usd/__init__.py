"""USD stages of the telescope, its modules, the robots and rollouts (the only package that
imports ``pxr``).

Every stage written here is Z up, 1 metre per unit, has a default prim that holds all of
its content, passes every ``pxr.UsdValidation`` validator with zero errors
(:func:`validate_stage`), and is written atomically: it is exported to a temporary file in
the destination folder and moved into place with ``os.replace``, so a failed export leaves
no half-written file.

Stages (``spacebot:stageKind`` on the default prim says which):

* ``module``: one per part kind of :mod:`warp_spacebot.missions.telescope` under ``modules/``
  (:data:`MODULE_FILES`), in the part's own frame. Parts meant to be simulated as payloads
  (BP modules, PM sub-assemblies) are ``UsdPhysics`` rigid bodies with ``MassAPI`` (mass,
  centre of mass, diagonal inertia, principal axes); the others carry their facts as
  ``spacebot:`` attributes. iSSIs are instanced references to ``issi.usda`` named after the
  interface, with ``spacebot:interfaceName`` and ``spacebot:role``. The three kinds of
  deployed BP module (inner ring, outer-ring corner, outer-ring edge: their side iSSIs face
  different ways) are one stage with a ``connection`` variant set.
* ``telescope``: ``telescope.usda`` composes the modules by instanceable references: 342
  segments are 7 hexagon meshes in the two sub-assembly stages (a ``PointInstancer`` each),
  instanced 108 times. Parts carry ``spacebot:partId``; the interface id of an iSSI prim is
  ``<partId>/<interfaceName>``. Assembled parts and stowed cargo are kinematic bodies (they
  are fixed to the telescope or to a satellite).
* ``robot``: a :class:`~warp_spacebot.design.RobotDesign` as a ``UsdPhysics`` articulation:
  ``ArticulationRootAPI`` on the robot prim, one rigid body per body of
  :class:`~warp_spacebot.sim.SpaceRobotSim` (base, link 1..Nm; the iSSI end effector and
  any payload merged into the last link, as in the simulator) with the simulator's own mass
  properties, revolute joints with axis, local frames and limits [deg], a free base (no
  joint to the world), zero gravity, plus visual geometry.
* ``rollout``: robots' bodies (and the payload, a child of the last link) as time-sampled
  transforms over a reference to the telescope stage, ``timeCodesPerSecond = 1 / dt``.

Quaternions are (x, y, z, w) everywhere in the package; :func:`to_gf_quat` and
:func:`from_gf_quat` are the one place that converts to and from ``Gf.Quatf(w, x, y, z)``.

Modules: :mod:`~warp_spacebot.usd.stage` (conversions, ``spacebot:`` attributes, validation,
atomic stage files, flattening), :mod:`~warp_spacebot.usd.geometry` (shapes, colours, mass
properties, iSSI references), :mod:`~warp_spacebot.usd.modules` (module stages),
:mod:`~warp_spacebot.usd.telescope` (the telescope stage), :mod:`~warp_spacebot.usd.robots`
(robot stages), :mod:`~warp_spacebot.usd.rollouts` (rollout stages),
:mod:`~warp_spacebot.usd.assets` (the committed ``usd_assets/`` tree) and
:mod:`~warp_spacebot.usd.render` (reading stages back, pictures).
"""

from __future__ import annotations

# ``default_telescope``, ``flatten_stage``, ``copy_stage`` and ``bp_connection_kinds`` are public
# but not in ``__all__`` (the demo, ``spacebot train`` and ``experiment space`` import the first
# three): re-exported by alias
from warp_spacebot.usd.assets import build_assets
from warp_spacebot.usd.assets import default_telescope as default_telescope
from warp_spacebot.usd.modules import MODULE_FILES, write_module_stages
from warp_spacebot.usd.modules import bp_connection_kinds as bp_connection_kinds
from warp_spacebot.usd.render import render_stage, world_transforms
from warp_spacebot.usd.robots import robot_body_properties, write_robot_stage
from warp_spacebot.usd.rollouts import default_robot_placement, write_rollout_stage
from warp_spacebot.usd.stage import copy_stage as copy_stage
from warp_spacebot.usd.stage import flatten_stage as flatten_stage
from warp_spacebot.usd.stage import from_gf_quat, to_gf_quat, validate_stage
from warp_spacebot.usd.telescope import write_telescope_stage

__all__ = [
    "MODULE_FILES",
    "to_gf_quat",
    "from_gf_quat",
    "validate_stage",
    "write_module_stages",
    "write_telescope_stage",
    "write_robot_stage",
    "write_rollout_stage",
    "build_assets",
    "robot_body_properties",
    "render_stage",
    "default_robot_placement",
    "world_transforms",
]
