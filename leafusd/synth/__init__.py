"""Test footage of falling flat objects, made the way the paper recorded it, with exact ground truth.

The motion comes from the Andersen–Pesavento–Wang falling-plate model (:mod:`leafusd.physics`), which moves the
plate in a vertical plane. That plane is turned by a yaw ψ (up to ±30°) to the image plane and precesses slowly
about the vertical; the object's outline has its own in-plane orientation φ on the plate; a pinhole camera looks at
it from slightly above (elevation ε), so the silhouette rotates in the image and foreshortens as the plate tilts. The
camera sees the plate's face: parameters whose plate turns edge-on (projected area below ``MIN_FACING`` of its
face-on area) are drawn again.

The model flutters for I* up to about 1.15. Near that end (I* 0.85-1.1) a swing descends 4-9 half-chords and
sweeps 5-8 half-chords sideways, as real leaves do; lower I* would glide several times farther than it falls.
The time scale (the model's characteristic speed) is set so that the clip descends 3.5-5 px a frame at 125 fps,
which gives a swing of 0.3-0.7 s (1.4-3 Hz).

Frames look like a camera's: the outline's exact area coverage of each pixel is rasterised (anti-aliased edges),
averaged over a short exposure (motion blur), shaded, lit unevenly (gradient and vignette), with static marks
on the monochrome background and signal-dependent Gaussian sensor noise.

Ground truth (``truth.json``) comes from the exact projected outline at each frame's mid-exposure time.

The package, one job a module: :mod:`~leafusd.synth.params` (the kinds of object, a clip's limits and
parameters), :mod:`~leafusd.synth.models` (the objects' outlines and textures), :mod:`~leafusd.synth.camera`
(the camera and the plate's pose), :mod:`~leafusd.synth.design` (a clip's parameters, drawn until it fits),
:mod:`~leafusd.synth.raster` (exact pixel coverage), :mod:`~leafusd.synth.conditions` (the run's conditions and
what each draws for a clip, the intruding hand among them), :mod:`~leafusd.synth.appearance` (textured objects
and walls, cast shadows), :mod:`~leafusd.synth.draw` (a clip's frames), :mod:`~leafusd.synth.truth` (the truth
document) and :mod:`~leafusd.synth.command` (:func:`synthesize` and the memory it takes).
"""

from ..features import polygon_features
from .camera import FOCAL_PX_480, Camera, frame_camera, plate_homographies, project
from .command import (
    DRAW_BASE_BYTES,
    DRAW_BYTES_PER_PIXEL,
    MAX_SIDE,
    MIN_SIDE,
    clip_drawing,
    clip_frames,
    synth_memory,
    synthesize,
)
from .conditions import (
    CLEAN,
    PRESETS,
    RNG_MIX,
    Conditions,
    clip_conditions,
    condition_rng,
    flicker_gains,
    make_conditions,
)
from .design import design_clip, exposure_offsets
from .draw import draw_clip, render_clip
from .models import SPRITE_DIR, ObjectModel, apply_h, leaf_model, object_model, paper_model, petal_model
from .params import KINDS, MARGIN_PX, MIN_FACING, MIN_FPS, MIN_TRAVEL, T_SETTLE, ClipParams, Kind
from .raster import coverage, polygon_coverage
from .truth import truth_document, truth_features, truth_sequence

__all__ = [
    "CLEAN", "DRAW_BASE_BYTES", "DRAW_BYTES_PER_PIXEL", "FOCAL_PX_480", "KINDS", "MARGIN_PX", "MAX_SIDE", "MIN_FACING",
    "MIN_FPS", "MIN_SIDE", "MIN_TRAVEL", "PRESETS", "RNG_MIX", "SPRITE_DIR", "T_SETTLE", "apply_h", "Camera",
    "clip_conditions", "clip_drawing", "clip_frames", "ClipParams", "condition_rng", "Conditions", "coverage",
    "design_clip", "draw_clip", "exposure_offsets", "flicker_gains", "frame_camera", "Kind", "leaf_model",
    "make_conditions", "object_model", "ObjectModel", "paper_model", "petal_model", "plate_homographies",
    "polygon_coverage", "polygon_features", "project", "render_clip", "synth_memory", "synthesize", "truth_document",
    "truth_features", "truth_sequence",
]
