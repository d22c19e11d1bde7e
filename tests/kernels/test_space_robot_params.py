"""The space robot's task-parameter layout: one table gives the host offsets and the struct."""

import numpy as np
import warp as wp

from warp_spacebot.kernels import space_robot as K
from warp_spacebot.kernels.space_robot import params

#: The host layout as the env's recorded tasks were written (a changed offset would silently
#: mix up the task arrays stored with a checkpoint).
RECORDED = {
    "P_TARGET": 0, "P_TARGET_N": 3, "P_GRASP": 6, "P_GRASP_N": 9, "P_PORT": 12, "P_PORT_N": 15,
    "P_CONN_E": 18, "P_CONN_N_E": 21, "P_BOX_C": 24, "P_BOX_H": 27, "P_STOW_P": 30,
    "P_STOW_Q": 33, "P_TOL": 37, "P_AXIAL": 38, "P_COS_ANGLE": 39, "P_SPEED": 40,
    "P_LINK_R": 41, "P_MASS": 42, "P_SIZE": 43, "P_LIMIT_MARGIN": 46, "P_LOG_SCALE": 47,
    "P_DISC_TARGET": 48, "P_REACH": 51, "P_SLOW_SCALE": 52, "P_CLEARANCE": 53,
    "NUM_FLOAT_PARAMS": 54,
    "I_REQUIREMENT": 0, "I_GRASP_PHASE": 1, "I_MOVING": 2, "I_HAS_PAYLOAD": 3, "I_POSE": 4,
    "I_TERM_COLLISION": 5, "I_TERM_LIMIT": 6, "I_MAX_STEPS": 7, "I_OBS": 8, "I_REWARD": 9,
    "I_RATE_EVENT": 10, "NUM_INT_PARAMS": 11,
}  # fmt: skip


def test_the_offsets_are_the_recorded_layout():
    assert {name: getattr(K, name) for name in RECORDED} == RECORDED


def test_the_offsets_tile_the_float_array():
    covered = [k for off, w in params.FLOAT_FIELDS.values() for k in range(off, off + w)]
    assert covered == list(range(params.NUM_FLOAT_PARAMS))
    assert sorted(params.INT_FIELDS.values()) == list(range(params.NUM_INT_PARAMS))


def test_the_struct_has_the_table_fields_and_task_params_fills_them():
    fp = np.arange(params.NUM_FLOAT_PARAMS, dtype=np.float64)
    ip = np.arange(params.NUM_INT_PARAMS, dtype=np.int32)
    for S in (wp.float32, wp.float64):
        fields = set(params.TaskParams[S].vars)
        assert fields == {n for n, _ in params.FLOAT_LAYOUT} | set(params.INT_LAYOUT)
        p = params.task_params(fp, ip, S)
        for name, (off, width) in params.FLOAT_FIELDS.items():
            value = getattr(p, name)
            got = [float(value)] if width == 1 else [float(x) for x in value]
            assert got == list(fp[off : off + width]), name
        assert [getattr(p, n) for n in params.INT_LAYOUT] == list(ip)


def test_the_facade_re_exports_every_submodule_name():
    assert {n for n in K.__all__ if not hasattr(K, n)} == set()
    assert K.env_post_step is K.step.env_post_step
    assert K.TaskParams is params.TaskParams
