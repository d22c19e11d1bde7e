"""Space-robot task parameters: the codes, the host layout and the kernels' struct.

A task's parameters live on the host as two flat arrays, :attr:`TaskGeometry.fp
<warp_spacebot.envs.space_robot.task.TaskGeometry>` (float64, ``NUM_FLOAT_PARAMS``) and
``TaskGeometry.ip`` (int32, ``NUM_INT_PARAMS``), and reach the kernels as one
:data:`TaskParams` struct (passed by value). Both views come from the one table
:data:`FLOAT_LAYOUT` / :data:`INT_LAYOUT`: the offsets (:data:`FLOAT_FIELDS`,
:data:`INT_FIELDS`, the ``P_*`` / ``I_*`` names the host code indexes with) are the running sums
of the widths, and the struct's fields are the table's names, so adding a parameter is one row.
Frames and units: ``docs/CONVENTIONS.md``.
"""

from typing import Any

import warp as wp

# ----------------------------------------------------------------------------- codes
REQ_MOVE_WITHIN = wp.constant(0)
REQ_CONNECT = wp.constant(1)
REQ_DISCONNECT = wp.constant(2)
MOVING_EE = wp.constant(0)
MOVING_PAYLOAD_IFACE = wp.constant(1)
OBSTACLE_BOX = wp.constant(0)
OBSTACLE_HEX = wp.constant(1)
ACTION_TORQUE = wp.constant(0)
ACTION_POSITION = wp.constant(1)
ACTION_VELOCITY = wp.constant(2)
#: Most arm joints the target modes' servo drives: the torque loops of ``actuate`` run to this
#: constant, so that Warp unrolls them (their adjoint is wrong as run-time loops).
SERVO_JOINTS = wp.constant(8)
OBS_THESIS = wp.constant(0)
OBS_RELATIVE = wp.constant(1)
REWARD_THESIS = wp.constant(0)
REWARD_PROGRESS = wp.constant(1)
#: Action modes by name (``SpaceRobotConfig.action_mode``).
ACTION_MODES = {"torque": 0, "joint_position": 1, "joint_velocity": 2}
#: Speed [m/s or rad/s] above which a step counts as diverged (handled like a non-finite one).
DIVERGED = wp.constant(1.0e4)

# ----------------------------------------------------------------------------- the one table
#: The float parameters in ``fp`` order: (:data:`TaskParams` field, width: 1 scalar, 3 vector,
#: 4 quaternion xyzw). World frame unless a row says otherwise.
FLOAT_LAYOUT: tuple[tuple[str, int], ...] = (
    ("target", 3),  # target point of the main requirement, world [m]
    ("target_n", 3),  # target interface outward axis, world
    ("grasp", 3),  # payload grasp iSSI centre (stowed), world [m]
    ("grasp_n", 3),  # its outward axis
    ("port", 3),  # port the payload is held on (disconnect), world [m]
    ("port_n", 3),  # its outward axis
    ("conn_e", 3),  # payload connecting iSSI centre in the payload (= ee) frame [m]
    ("conn_n_e", 3),  # its outward axis in the payload frame
    ("box_c", 3),  # payload collision box centre in the payload frame [m]
    ("box_h", 3),  # its half extents [m]
    ("stow_p", 3),  # payload frame origin while stowed, world [m]
    ("stow_q", 4),  # payload frame orientation while stowed, quaternion xyzw
    ("tolerance", 1),  # move-within / disconnect distance [m]
    ("axial_tolerance", 1),  # connect: axial tolerance [m]
    ("cos_angle", 1),  # connect: cos(angle tolerance)
    ("speed_tolerance", 1),  # connect: speed tolerance [m/s]
    ("link_radius", 1),  # link capsule radius [m]
    ("payload_mass", 1),  # payload mass for the observation [kg]
    ("payload_size", 3),  # payload size for the observation [m]
    ("limit_margin", 1),  # relative margin past a joint limit that counts as exceeded
    ("log_scale", 1),  # d0 of the progress potential [m]
    ("disc_target", 3),  # disconnect shaping target of the connecting iSSI [m]
    ("reach", 1),  # radius about the base centre that bounds robot and payload [m]
    ("slow_scale", 1),  # d_v of the speed potential [m]
    ("clearance", 1),  # distance closer than which a shape counts as touching [m]
)
#: The int parameters in ``ip`` order (:data:`TaskParams` fields of type ``int``).
INT_LAYOUT: tuple[str, ...] = (
    "requirement",  # REQ_* code of the main requirement
    "grasp_phase",  # 1: the sub-mission starts with a grasp (phase 0)
    "moving",  # MOVING_* element of the main requirement
    "has_payload",
    "pose",  # 1: move-within also needs the axis and the speed (requirements module)
    "terminate_on_collision",
    "terminate_on_limit",
    "max_steps",
    "observation",  # OBS_THESIS or OBS_RELATIVE
    "reward",  # REWARD_THESIS or REWARD_PROGRESS
    "rate_event",  # 1: a joint past its rate limit also counts as exceeded
)


def _float_offsets(layout: tuple[tuple[str, int], ...]) -> dict[str, tuple[int, int]]:
    """Field -> (offset in ``fp``, width): the running sum of the widths of ``layout``."""
    out, k = {}, 0
    for name, width in layout:
        out[name] = (k, width)
        k += width
    return out


#: :data:`TaskParams` field -> (offset in ``fp``, width), from :data:`FLOAT_LAYOUT`.
FLOAT_FIELDS = _float_offsets(FLOAT_LAYOUT)
NUM_FLOAT_PARAMS = sum(width for _, width in FLOAT_LAYOUT)
#: :data:`TaskParams` int field -> offset in ``ip``, from :data:`INT_LAYOUT`.
INT_FIELDS = {name: k for k, name in enumerate(INT_LAYOUT)}
NUM_INT_PARAMS = len(INT_LAYOUT)

# The offsets under the names the host code indexes ``fp`` / ``ip`` with (derived, never typed).
P_TARGET = FLOAT_FIELDS["target"][0]
P_TARGET_N = FLOAT_FIELDS["target_n"][0]
P_GRASP = FLOAT_FIELDS["grasp"][0]
P_GRASP_N = FLOAT_FIELDS["grasp_n"][0]
P_PORT = FLOAT_FIELDS["port"][0]
P_PORT_N = FLOAT_FIELDS["port_n"][0]
P_CONN_E = FLOAT_FIELDS["conn_e"][0]
P_CONN_N_E = FLOAT_FIELDS["conn_n_e"][0]
P_BOX_C = FLOAT_FIELDS["box_c"][0]
P_BOX_H = FLOAT_FIELDS["box_h"][0]
P_STOW_P = FLOAT_FIELDS["stow_p"][0]
P_STOW_Q = FLOAT_FIELDS["stow_q"][0]
P_TOL = FLOAT_FIELDS["tolerance"][0]
P_AXIAL = FLOAT_FIELDS["axial_tolerance"][0]
P_COS_ANGLE = FLOAT_FIELDS["cos_angle"][0]
P_SPEED = FLOAT_FIELDS["speed_tolerance"][0]
P_LINK_R = FLOAT_FIELDS["link_radius"][0]
P_MASS = FLOAT_FIELDS["payload_mass"][0]
P_SIZE = FLOAT_FIELDS["payload_size"][0]
P_LIMIT_MARGIN = FLOAT_FIELDS["limit_margin"][0]
P_LOG_SCALE = FLOAT_FIELDS["log_scale"][0]
P_DISC_TARGET = FLOAT_FIELDS["disc_target"][0]
P_REACH = FLOAT_FIELDS["reach"][0]
P_SLOW_SCALE = FLOAT_FIELDS["slow_scale"][0]
P_CLEARANCE = FLOAT_FIELDS["clearance"][0]
I_REQUIREMENT = INT_FIELDS["requirement"]
I_GRASP_PHASE = INT_FIELDS["grasp_phase"]
I_MOVING = INT_FIELDS["moving"]
I_HAS_PAYLOAD = INT_FIELDS["has_payload"]
I_POSE = INT_FIELDS["pose"]
I_TERM_COLLISION = INT_FIELDS["terminate_on_collision"]
I_TERM_LIMIT = INT_FIELDS["terminate_on_limit"]
I_MAX_STEPS = INT_FIELDS["max_steps"]
I_OBS = INT_FIELDS["observation"]
I_REWARD = INT_FIELDS["reward"]
I_RATE_EVENT = INT_FIELDS["rate_event"]


# ----------------------------------------------------------------------------- the struct
def _struct(name: str, S: type, fields: dict) -> Any:
    """A ``wp.struct`` named ``<name>_<S>`` with the annotated ``fields``."""
    name = f"{name}_{S.__name__}"
    cls = type(name, (), {"__annotations__": fields, "__module__": __name__, "__qualname__": name})
    return wp.struct(cls)


def _field_type(S: type, width: int) -> type:
    return {1: S, 3: wp.types.vector(3, S), 4: wp.types.quaternion(S)}[width]


def _task_params_struct(S: type) -> Any:
    """The :data:`TaskParams` struct of scalar type ``S`` (the fields' meaning: the rows of
    :data:`FLOAT_LAYOUT` / :data:`INT_LAYOUT`; vectors and quaternions in ``S``, codes and
    flags ``int``)."""
    fields = {name: _field_type(S, w) for name, (_, w) in FLOAT_FIELDS.items()}
    fields.update(dict.fromkeys(INT_FIELDS, int))
    return _struct("TaskParams", S, fields)


#: One task's parameters as the kernels take them (a ``wp.struct`` per env dtype, passed by
#: value): the requirement's targets and tolerances, the payload geometry, the flags that
#: choose the requirement, observation and reward. Build one with :func:`task_params`.
TaskParams = {S: _task_params_struct(S) for S in (wp.float32, wp.float64)}


def _obstacles_struct(S: type) -> Any:
    """The :data:`Obstacles` struct of scalar type ``S``."""
    v3 = wp.array(dtype=wp.types.vector(3, S))
    m33 = wp.array(dtype=wp.types.matrix((3, 3), S))
    fields = {"kind": wp.array(dtype=int), "pos": v3, "rot": m33, "half": v3}
    return _struct("Obstacles", S, {**fields, "bound": wp.array(dtype=S)})


#: The array fields of :data:`ActuatorParams`, in order.
ACTUATOR_ARRAYS = (
    "base_limits",
    "joint_torque",
    "joint_rate",
    "joint_limit",
    "target_range",
    "servo_params",
)


def _actuator_params_struct(S: type) -> Any:
    """The :data:`ActuatorParams` struct of scalar type ``S``."""
    fields = dict.fromkeys(ACTUATOR_ARRAYS, wp.array(dtype=S))
    return _struct("ActuatorParams", S, {**fields, "mode": int, "servo": int})


#: A task's static obstacles as the collision blocks take them (a ``wp.struct`` per env dtype):
#: ``kind`` (M,) int ``OBSTACLE_*``, ``pos`` (M,) vec3 centre, world [m], ``rot`` (M,) mat33
#: world from local, ``half`` (M,) vec3 half extents (a hexagonal prism: apothem, unused, half
#: depth) [m], ``bound`` (M,) bounding-sphere radius [m] (the broad phase). At most 31.
Obstacles = {S: _obstacles_struct(S) for S in (wp.float32, wp.float64)}

#: The actuator models' constants (a ``wp.struct`` per env dtype; no gradient): ``base_limits``
#: (2,) ``[F_max [N], T_max [N m]]``, ``joint_torque`` / ``joint_rate`` / ``joint_limit`` /
#: ``target_range`` (Nm,) [N m, rad/s, rad, rad], ``servo_params`` (4,) ``[w_n [rad/s], zeta,
#: t_s [s], brake fraction]``, ``mode`` the ``ACTION_*`` code, ``servo`` 1 to keep the joint
#: rates inside the braking envelope. Build one with :func:`actuator_params`.
ActuatorParams = {S: _actuator_params_struct(S) for S in (wp.float32, wp.float64)}


def obstacle_set(kind: Any, pos: Any, rot: Any, half: Any, bound: Any, dtype: type) -> Any:
    """The :data:`Obstacles` of the (already built) device arrays, for the env dtype ``dtype``."""
    o = Obstacles[dtype]()
    o.kind, o.pos, o.rot, o.half, o.bound = kind, pos, rot, half, bound
    return o


def actuator_params(arrays: dict, mode: int, servo: int, dtype: type) -> Any:
    """The :data:`ActuatorParams` of the device arrays ``arrays`` (field name -> array), the
    ``ACTION_*`` ``mode`` and the ``servo`` flag, for the env dtype ``dtype``."""
    p = ActuatorParams[dtype]()
    for name, value in arrays.items():
        setattr(p, name, value)
    p.mode, p.servo = int(mode), int(servo)
    return p


def task_params(fp: Any, ip: Any, dtype: type) -> Any:
    """The :data:`TaskParams` of the host arrays ``fp`` (``NUM_FLOAT_PARAMS``,) and ``ip``
    (``NUM_INT_PARAMS``,) (layout above) for the env dtype ``dtype`` (``wp.float32`` or
    ``wp.float64``); the one place where the host view becomes the kernels' struct."""
    p = TaskParams[dtype]()
    for name, (k, w) in FLOAT_FIELDS.items():
        values = [float(x) for x in fp[k : k + w]]
        setattr(p, name, values[0] if w == 1 else _field_type(dtype, w)(*values))
    for name, k in INT_FIELDS.items():
        setattr(p, name, int(ip[k]))
    return p
