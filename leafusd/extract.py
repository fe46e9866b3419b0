"""Feature extraction from video: the public names of :mod:`leafusd.extraction`, where the code and the
derivations live (``from leafusd import extract; extract.extract([...])``)."""

from __future__ import annotations

from .extraction.background import BACKGROUNDS, GREY_CONVERSION, median_background, median_network, sample_indices
from .extraction.camera import (
    REGISTRATION_TOLERANCE,
    FrameBackground,
    Registration,
    camera_shifts,
    frame_gain,
    is_grey,
    noise_floor,
    shift_image,
)
from .extraction.clip import GAP_REASONS, ClipResult, extract_clip
from .extraction.command import clip_names, extract, read_mask
from .extraction.overlay import draw_overlay
from .extraction.segment import NOISE_SIGMAS, Region, Segmenter
from .extraction.shadow import SHADOW_CHROMA, SHADOW_DARKEST, shadow_pixels
from .extraction.track import MERGE_RATIO, TRACK_GATE, track

__all__ = [
    "BACKGROUNDS", "GAP_REASONS", "GREY_CONVERSION", "MERGE_RATIO", "NOISE_SIGMAS", "REGISTRATION_TOLERANCE",
    "SHADOW_CHROMA", "SHADOW_DARKEST", "TRACK_GATE", "ClipResult", "FrameBackground", "Region", "Registration",
    "Segmenter", "camera_shifts", "clip_names", "draw_overlay", "extract", "extract_clip", "frame_gain", "is_grey",
    "median_background", "median_network", "noise_floor", "read_mask", "sample_indices", "shadow_pixels",
    "shift_image", "track",
]
