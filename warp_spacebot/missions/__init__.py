"""Missions, sub-missions and trajectories as data (thesis ch. 3, appendix A).

* :mod:`~warp_spacebot.missions.components`: tasks, payloads and requirements (table 3.1).
* :mod:`~warp_spacebot.missions.trajectories`: table 3.3 reference trajectories (quintic).
* :mod:`~warp_spacebot.missions.missions`: sub-missions and the inner BP, outer BP and PM
  missions with start conditions from :mod:`warp_spacebot.missions.telescope`.
* The telescope of appendix A as data: :mod:`~warp_spacebot.missions.parts` (its numbers,
  frame maths, mass budgets, interface and part records),
  :mod:`~warp_spacebot.missions.payloads` (sub-assemblies and the carried payloads) and
  :mod:`~warp_spacebot.missions.telescope` (the :class:`Telescope` and
  :func:`build_telescope`). This facade exports each one's ``__all__``.
* :mod:`~warp_spacebot.missions.designs`: the thesis's Ta-DAH and ORCHID robot designs.
* :mod:`~warp_spacebot.missions.names`: mission keys (``inner_bp``) and task names
  (``inner-bp``), converted and checked by :func:`mission_key` / :func:`mission_name`.
"""

from warp_spacebot.missions import parts, payloads, telescope
from warp_spacebot.missions.components import (
    PayloadKind,
    Requirement,
    Task,
    parse_payload,
    parse_requirement,
    parse_task,
)
from warp_spacebot.missions.designs import ORCHID_V, TADAH_FINAL, orchid_design, thesis_designs
from warp_spacebot.missions.missions import (
    Mission,
    StartCondition,
    SubMission,
    build_missions,
    get_mission,
    make_sub_mission,
)
from warp_spacebot.missions.names import (
    MISSION_NAMES,
    MISSION_TASK_NAMES,
    is_mission,
    mission_key,
    mission_name,
)
from warp_spacebot.missions.parts import *  # noqa: F403
from warp_spacebot.missions.payloads import *  # noqa: F403
from warp_spacebot.missions.telescope import *  # noqa: F403
from warp_spacebot.missions.trajectories import (
    TABLE_3_3,
    TABLE_3_3_CORRECTIONS,
    Trajectory,
    quintic_trajectory,
    table_3_3_poses,
    task_trajectory,
)

__all__ = [
    "PayloadKind",
    "Requirement",
    "Task",
    "parse_payload",
    "parse_requirement",
    "parse_task",
    "ORCHID_V",
    "TADAH_FINAL",
    "orchid_design",
    "thesis_designs",
    "MISSION_NAMES",
    "MISSION_TASK_NAMES",
    "is_mission",
    "mission_key",
    "mission_name",
    "Mission",
    "StartCondition",
    "SubMission",
    "build_missions",
    "get_mission",
    "make_sub_mission",
    "TABLE_3_3",
    "TABLE_3_3_CORRECTIONS",
    "Trajectory",
    "quintic_trajectory",
    "table_3_3_poses",
    "task_trajectory",
]
__all__ += parts.__all__ + payloads.__all__ + telescope.__all__
