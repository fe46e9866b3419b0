"""What fixes a clip: the kinds of object and their sizes, the limits every clip keeps, and a clip's parameters."""

from __future__ import annotations

from dataclasses import dataclass

from .. import renderscene

EXPOSURE = 0.2  # fraction of the frame interval the shutter is open (1/625 s at 125 fps)
EXPOSURE_SAMPLES = 5
MIN_FACING = 0.15
MARGIN_PX = 6  # the object stays this far from the frame border
#: The centroid travels at least this many object sizes over a clip, so that no pixel is covered in most
#: frames (a per-clip median background needs that, and so does any camera set-up of the paper's kind).
MIN_TRAVEL = 2.2
#: Frames a clip has at 125 fps (0.4-0.7 s of fall, as the paper recorded); a slower camera sees fewer.
CLIP_FRAMES = (50, 90)
#: The slowest camera: the shortest clip gets round(50 fps / 125) frames, and its truth needs two (dx and dy are
#: differences between frames), which takes 3.75 fps.
MIN_FPS = 125.0 * 1.5 / CLIP_FRAMES[0]
#: The fastest camera: a scene's own highest frame rate. A clip keeps its frames above 125 fps and lasts less, so at
#: 2000 fps no view of 40 falls travels far enough; 1000 fps still draws.
MAX_FPS = float(renderscene.MAX_FPS)
T_SETTLE = (60.0, 100.0)  # dimensionless start times: past the release transient, in periodic flutter


@dataclass(frozen=True)
class Kind:
    inertia: tuple[float, float]  # dimensionless moment of inertia I*: flutter, near the tumbling transition
    size_m: tuple[float, float]  # largest dimension of the outline, metres
    distance_m: float  # camera to the fall, metres
    background_rgb: tuple[int, int, int]
    descent_px: tuple[float, float]  # mean descent, px per frame at 125 fps


KINDS = {
    "leaf": Kind((0.85, 1.1), (0.075, 0.095), 1.6, (64, 80, 100), (3.5, 5.0)),
    "petal": Kind((0.8, 1.05), (0.022, 0.028), 0.55, (38, 62, 50), (3.5, 5.0)),
    "paper": Kind((0.9, 1.12), (0.07, 0.09), 1.7, (52, 58, 70), (3.5, 5.0)),
}


@dataclass(frozen=True)
class ClipParams:
    """Everything that fixes one clip; written to capture.json so a clip can be explained."""

    name: str
    frames: int
    inertia: float
    theta0_rad: float
    t_start: float  # dimensionless model time at frame 0
    rate: float  # dimensionless model time per second
    yaw_deg: float  # ψ: fall plane to image plane
    precession_deg_s: float
    elevation_deg: float  # ε: the camera looks down by this much
    phi_deg: float  # outline orientation on the plate
    size_m: float
    distance_m: float
    shape: str  # sprite file or procedural shape
    offset_m: tuple[float, float]  # placement of the trajectory in the camera's right/up directions

    @classmethod
    def from_capture(cls, entry: dict) -> ClipParams:
        """The parameters of a capture.json ``clips[]`` entry (its ``conditions`` are not the clip's motion)."""
        fields = {k: v for k, v in entry.items() if k != "conditions"}
        return cls(**{**fields, "offset_m": tuple(fields["offset_m"])})
