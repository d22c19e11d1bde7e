"""Stage files: the authoring basics every stage of :mod:`warp_spacebot.usd` shares.

Quaternion and vector conversion to ``Gf`` types (:func:`to_gf_quat` and
:func:`from_gf_quat`, the one place that converts to and from ``Gf.Quatf(w, x, y, z)``),
``spacebot:`` attributes, validation (:func:`validate_stage`), the atomic stage file
(``_StageFile``: authored in a temporary file next to its destination, moved into place with
``os.replace``; ``_authoring`` discards it when its builder raises), :func:`flatten_stage`
and :func:`copy_stage`.
"""

from __future__ import annotations

import functools
import os
import tempfile
from pathlib import Path

import numpy as np
from pxr import Gf, Sdf, Usd, UsdGeom, UsdValidation, Vt

from warp_spacebot.io import atomic_path


def to_gf_quat(q_xyzw) -> Gf.Quatf:
    """Quaternion (x, y, z, w) -> ``Gf.Quatf(w, x, y, z)``."""
    x, y, z, w = (round(float(v), 9) + 0.0 for v in q_xyzw)
    return Gf.Quatf(w, x, y, z)


def from_gf_quat(q) -> np.ndarray:
    """``Gf.Quatf`` / ``Gf.Quatd`` -> (4,) float64 quaternion (x, y, z, w)."""
    im = q.GetImaginary()
    return np.array([im[0], im[1], im[2], q.GetReal()], dtype=np.float64)


def _r(x) -> float:
    """Round to 1e-9 (and drop -0.0) so written files do not depend on last-bit noise."""
    return round(float(x), 9) + 0.0


def _vec3f(v) -> Gf.Vec3f:
    return Gf.Vec3f(*(_r(x) for x in v))


def _vec3d(v) -> Gf.Vec3d:
    return Gf.Vec3d(*(_r(x) for x in v))


def validate_stage(stage) -> list[str]:
    """Run every registered ``UsdValidation`` validator on a stage.

    Args:
        stage: A ``Usd.Stage`` or a path to open.

    Returns:
        ``"<error name>: <message>"`` for every error (empty when the stage is valid).
    """
    if not isinstance(stage, Usd.Stage):
        stage = Usd.Stage.Open(str(stage))
    validators = UsdValidation.ValidationRegistry().GetOrLoadAllValidators()
    errors = UsdValidation.ValidationContext(validators).Validate(stage)
    return [
        f"{e.GetName()}: {e.GetMessage()}"
        for e in errors
        if e.GetType() == UsdValidation.ValidationErrorType.Error
    ]


_LIVE: list = []  # stage files being authored (discarded if their builder fails)


def _authoring(fn):
    """Discard the temporary files of a builder that raises."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        mark = len(_LIVE)
        try:
            return fn(*args, **kwargs)
        except BaseException:
            for sf in _LIVE[mark:]:
                sf.discard()
            raise
        finally:
            del _LIVE[mark:]

    return wrapper


class _StageFile:
    """A stage authored directly in a temporary file next to its destination (so relative
    references resolve while authoring), moved into place by :meth:`commit`."""

    def __init__(self, path, root_name: str, stage_kind: str, doc: str):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(
            prefix=f".{self.path.stem}.", suffix=".usda", dir=self.path.parent
        )
        os.close(fd)
        os.unlink(tmp)
        self.tmp = tmp
        _LIVE.append(self)
        try:
            self.stage = Usd.Stage.CreateNew(tmp)
            UsdGeom.SetStageUpAxis(self.stage, UsdGeom.Tokens.z)
            UsdGeom.SetStageMetersPerUnit(self.stage, 1.0)
            self.root = UsdGeom.Xform.Define(self.stage, f"/{root_name}").GetPrim()
            self.stage.SetDefaultPrim(self.root)
            self.stage.GetRootLayer().documentation = doc
            _attr(self.root, "stageKind", stage_kind)
        except BaseException:
            self.discard()
            raise

    def __enter__(self) -> _StageFile:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.discard()

    def discard(self) -> None:
        """Remove the temporary file."""
        if os.path.exists(self.tmp):
            os.unlink(self.tmp)

    def commit(self, validate: bool = True) -> Path:
        """Save, optionally validate, and move into place (atomic)."""
        try:
            if not self.stage.GetRootLayer().Save():
                raise OSError(f"could not save the stage to {self.tmp}")
            if validate:
                errors = validate_stage(self.stage)
                if errors:
                    raise RuntimeError(
                        f"{self.path.name} fails USD validation: " + "; ".join(errors[:5])
                    )
            os.replace(self.tmp, self.path)
        except BaseException:
            self.discard()
            raise
        return self.path


_SDF_TYPES = {
    str: Sdf.ValueTypeNames.String,
    float: Sdf.ValueTypeNames.Double,
    int: Sdf.ValueTypeNames.Int,
    bool: Sdf.ValueTypeNames.Bool,
}


def _attr(prim: Usd.Prim, name: str, value, type_name=None) -> None:
    """A custom ``spacebot:<name>`` attribute."""
    if type_name is None:
        if isinstance(value, (tuple, list, np.ndarray)):
            arr = list(value)
            if arr and isinstance(arr[0], str):
                type_name = Sdf.ValueTypeNames.StringArray
            else:
                type_name = Sdf.ValueTypeNames.DoubleArray
                value = Vt.DoubleArray([float(v) for v in arr])
        else:
            type_name = _SDF_TYPES[type(value)]
    prim.CreateAttribute(f"spacebot:{name}", type_name, custom=True).Set(value)


def flatten_stage(source, path) -> Path:
    """Write ``source``'s composed stage as one self-contained layer at ``path`` (atomic).

    Every reference of ``source`` (the telescope's module stages, ...) is resolved into the
    new file, so it can be copied without the files it came from.

    Args:
        source: A stage file.
        path: Output ``.usda``.

    Returns:
        ``Path(path)``.
    """
    stage = Usd.Stage.Open(str(source))
    if stage is None:
        raise ValueError(f"stage {str(source)!r} cannot be opened")
    layer = stage.Flatten()
    path = Path(path)
    with atomic_path(path) as tmp:
        if not layer.Export(str(tmp)):
            raise OSError(f"cannot write {path}")
    return path


def copy_stage(source, path) -> Path:
    """Copy the layer ``source`` to ``path`` (atomic), its relative asset paths (references,
    sublayers) rewritten to point from ``path``'s folder at the same files.

    Unlike :func:`flatten_stage` the copy still references the telescope (a rollout stays
    small); it needs the referenced files where they were.

    Args:
        source: A ``.usda`` file.
        path: Output ``.usda``.

    Returns:
        ``Path(path)``.
    """
    from pxr import UsdUtils

    source, path = Path(source).resolve(), Path(path)
    layer = Sdf.Layer.OpenAsAnonymous(str(source))
    if layer is None:
        raise ValueError(f"stage {str(source)!r} cannot be opened")
    here = path.resolve().parent

    def move(asset: str) -> str:
        if not asset or os.path.isabs(asset) or ":" in asset.split("/")[0]:
            return asset  # absolute, or a URI / search path: as it was
        return os.path.relpath(source.parent / asset, here).replace(os.sep, "/")

    UsdUtils.ModifyAssetPaths(layer, move)
    with atomic_path(path) as tmp:
        if not layer.Export(str(tmp)):
            raise OSError(f"cannot write {path}")
    return path
