"""USD stages that tests and benchmarks build to measure a reader's bounds (pxr imported on first use)."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def instancer(stage, count: int, frames: int = 1) -> None:
    """A PointInstancer of ``count`` quads at /World/leaves in ``stage``, its positions drawn afresh at each of
    ``frames`` time codes (the default position only, for one frame, sets no time range)."""
    from pxr import UsdGeom, Vt

    if frames > 1:
        stage.SetStartTimeCode(0)
        stage.SetEndTimeCode(frames - 1)
    inst = UsdGeom.PointInstancer.Define(stage, "/World/leaves")
    card = UsdGeom.Mesh.Define(stage, "/World/leaves/proto/card")
    card.GetPointsAttr().Set([(0, 0, 0), (1, 0, 0), (1, 1, 0), (0, 1, 0)])
    card.GetFaceVertexCountsAttr().Set([4])
    card.GetFaceVertexIndicesAttr().Set([0, 1, 2, 3])
    inst.GetPrototypesRel().SetTargets(["/World/leaves/proto"])
    rng = np.random.default_rng(0)
    for f in range(frames):
        positions = Vt.Vec3fArray.FromNumpy(rng.random((count, 3)).astype(np.float32))
        inst.GetPositionsAttr().Set(positions, f) if frames > 1 else inst.GetPositionsAttr().Set(positions)
    inst.GetProtoIndicesAttr().Set(Vt.IntArray.FromNumpy(np.zeros(count, np.int32)))


def saved(path: Path, build) -> Path:
    """A new stage at ``path``, made by ``build(stage)`` and saved."""
    from pxr import Usd

    stage = Usd.Stage.CreateNew(str(path))
    build(stage)
    stage.GetRootLayer().Save()
    return path
