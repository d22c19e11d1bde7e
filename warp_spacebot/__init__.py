"""warp-spacebot: differentiable free-flying space robots in Warp, with RL design tools."""

from warp_spacebot.design import (
    FORM_FACTORS,
    ActuatorLimits,
    EndEffector,
    FormFactor,
    LinkMassModel,
    Payload,
    RobotDesign,
)

__all__ = [
    "FORM_FACTORS",
    "ActuatorLimits",
    "EndEffector",
    "FormFactor",
    "LinkMassModel",
    "Payload",
    "RobotDesign",
]

__version__ = "0.1.0"
