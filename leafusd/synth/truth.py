"""The ground truth of synthesized footage: a features document from each clip's exact outlines, and the same
document without drawing a frame."""

from __future__ import annotations

import numpy as np

from .. import __version__
from ..errors import check_choice
from ..features import MEASURED, polygon_features
from ..files import video
from ..records import sequence_record
from .camera import Camera, frame_camera, plate_homographies, project
from .design import design_clip
from .models import object_model
from .params import KINDS


def truth_sequence(name: str, file: str, outlines: np.ndarray, size: tuple[int, int]) -> dict:
    """The truth of one clip, a features ``sequences[]`` entry, from its exact outlines ((n, k, 2) image px)."""
    feats = [polygon_features(o) for o in outlines]
    per_frame = {k: np.array([f[k] for f in feats]) for k in MEASURED}
    return sequence_record(name, file, size, np.arange(len(outlines)), per_frame)


def truth_document(sequences: list[dict], fps: float, kind: str, cam: Camera, generator: str) -> dict:
    """The features document (``leafusd.features``) of clips' truth ``sequences``, filmed by ``cam`` at ``fps``."""
    return {"format": "leafusd.features", "version": 1, "fps": fps, "pixel_size": KINDS[kind].distance_m / cam.focal,
            "generator": generator, "sequences": sequences}


def truth_features(
    *, clips: int, seed: int = 0, fps: float = 125.0, size: tuple[int, int] = (480, 420), kind: str = "leaf"
) -> dict:
    """The truth document that :func:`synthesize` would write, without rendering or encoding any frame.

    Fast (the falling-plate model and the outline only), for tests and benchmarks of the later stages.
    """
    check_choice("kind", kind, KINDS)
    width, height = size
    cam = frame_camera(size)
    sequences = []
    for i in range(clips):
        rng = np.random.default_rng([seed, i])
        name = f"clip_{i:03d}"
        model = object_model(kind, rng)
        p, fall = design_clip(name, kind, model, cam, fps, rng)
        cam_p = Camera(cam.focal, width, height, np.radians(p.elevation_deg))
        hs, _ = plate_homographies(fall, p, cam_p, np.arange(p.frames) / fps)
        file = name + video.CODECS["h264"][1]
        sequences.append(truth_sequence(name, file, project(hs, model.outline), size))
    return truth_document(sequences, fps, kind, cam, f"leafusd synth {__version__} (truth only)")
