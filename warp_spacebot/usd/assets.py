"""The committed ``usd_assets/`` tree of a source checkout: :func:`default_telescope` (its
telescope stage) and :func:`build_assets` (regenerates the module, telescope and thesis
robot stages).
"""

from __future__ import annotations

from pathlib import Path

from warp_spacebot.usd.modules import write_module_stages
from warp_spacebot.usd.robots import write_robot_stage
from warp_spacebot.usd.stage import _authoring
from warp_spacebot.usd.telescope import write_telescope_stage


@_authoring
def default_telescope() -> Path | None:
    """The committed ``usd_assets/telescope.usda`` of this checkout, or None (a wheel)."""
    default = Path(__file__).resolve().parents[2] / "usd_assets" / "telescope.usda"
    return default if default.exists() else None


def build_assets(folder, validate: bool = True) -> list[Path]:
    """Regenerate the committed ``usd_assets/`` tree into ``folder``: the module stages, the
    telescope stage and the thesis robots (:func:`warp_spacebot.missions.designs.thesis_designs`).

    Returns:
        Every written path.
    """
    from warp_spacebot.missions.designs import thesis_designs

    folder = Path(folder)
    out = write_module_stages(folder / "modules", validate=validate)
    out.append(write_telescope_stage(folder / "telescope.usda", validate=validate))
    for name, design in thesis_designs().items():
        prim = "".join(w.capitalize() for w in name.split("_"))
        out.append(
            write_robot_stage(
                folder / "robots" / f"{name}.usda", design, name=prim, validate=validate
            )
        )
    return out
