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
"""

from __future__ import annotations

import colorsys
import math
import re
from collections.abc import Callable, Iterator
from dataclasses import asdict, dataclass, replace
from functools import cache
from pathlib import Path

import cv2
import numpy as np

from . import __version__, memory, physics
from . import synth_objects as objects
from .errors import InputError, check_choice
from .features import MEASURED, polygon_features, polygon_moments, sequence_record
from .files import atomic, jsonio, video
from .memory import Need, fits, largest
from .parallel import check_jobs, ordered_map

SPRITE_DIR = Path(__file__).resolve().parent / "data" / "sprites"

#: Horizontal focal length in px for a 480 px wide frame (about 19° of view); scales with the width.
FOCAL_PX_480 = 1400.0
SUPERSAMPLE = 16  # strips per pixel row in the coverage rasteriser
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


# ---------------------------------------------------------------------------------------------- object models
@dataclass(frozen=True)
class ObjectModel:
    """Outline in unit plate coordinates (max radius 1, b up) and a texture mapped onto it.

    outline : (n, 2) float64
    texture : (h, w, 3) float32, RGB 0-255
    unit_from_tex : (3, 3) float64, maps OpenCV texture pixel coordinates to plate coordinates
    """

    outline: np.ndarray
    texture: np.ndarray
    unit_from_tex: np.ndarray
    name: str


def _normalise(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Centre on the area centroid, b up, max radius 1; returns the polygon and the 3x3 map applied."""
    _, cx, cy, *_ = polygon_moments(poly)
    s = 1.0 / np.max(np.hypot(poly[:, 0] - cx, poly[:, 1] - cy))
    m = np.array([[s, 0.0, -s * cx], [0.0, -s, s * cy], [0.0, 0.0, 1.0]])
    return apply_h(m, poly), m


def apply_h(h: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Apply a 3x3 projective map to (n, 2) points."""
    p = np.c_[pts, np.ones(len(pts))] @ h.T
    return p[:, :2] / p[:, 2:3]


@cache
def leaf_model(index: int) -> ObjectModel:
    """A CC0 maple-leaf sprite: its outline without the petiole (opened away), its colours as the texture."""
    path = SPRITE_DIR / f"leaf_{index:02d}.png"
    rgba = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if rgba is None or rgba.ndim != 3 or rgba.shape[2] != 4:
        raise InputError(f"{path}: not an RGBA sprite")
    alpha = rgba[..., 3]
    mask = (alpha >= 128).astype(np.uint8)
    k = int(0.06 * max(mask.shape)) | 1
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    c = max(contours, key=cv2.contourArea)
    poly = cv2.approxPolyDP(c, 0.6, True)[:, 0, :].astype(np.float64)  # OpenCV pixel-centre coordinates
    outline, unit_from_tex = _normalise(poly)
    rgb = cv2.cvtColor(rgba[..., :3], cv2.COLOR_BGR2RGB)
    # Colour the outside and the holes from the leaf itself so bilinear lookups at the edge stay leaf-coloured.
    rgb = cv2.inpaint(rgb, (alpha < 128).astype(np.uint8), 3, cv2.INPAINT_TELEA)
    return ObjectModel(outline, rgb.astype(np.float32), unit_from_tex, path.name)


def _procedural_texture(base: tuple[float, float, float], tip: tuple[float, float, float]) -> np.ndarray:
    n = 128
    yy = np.linspace(1.0, 0.0, n, dtype=np.float32)[:, None, None]
    return (np.array(base, np.float32) * (1 - yy) + np.array(tip, np.float32) * yy) * np.ones((n, n, 3), np.float32)


def _unit_from_square_tex(n: int = 128) -> np.ndarray:
    s = 2.0 / n
    return np.array([[s, 0.0, -1.0 + s / 2], [0.0, -s, 1.0 - s / 2], [0.0, 0.0, 1.0]])


@cache
def petal_model() -> ObjectModel:
    """A cherry petal: an obovate outline with a notch at the tip, pale pink with a deeper base."""
    t = np.linspace(0.0, 2 * np.pi, 160, endpoint=False)
    a = 0.62 * np.sin(t) * (0.78 + 0.22 * np.cos(t))
    b = np.cos(t) - 0.2 * np.exp(-((np.angle(np.exp(1j * t)) / 0.22) ** 2))
    outline, m = _normalise(np.c_[a, -b])  # tip (notch) up
    tex = _procedural_texture((226, 150, 176), (250, 214, 226))
    return ObjectModel(outline, tex, _unit_from_square_tex(), "petal")


@cache
def paper_model() -> ObjectModel:
    """A card of paper, 1 : 0.7, corners rounded by 3% of the length."""
    w, h, r = 1.0, 0.7, 0.03
    corners = [(w / 2 - r, h / 2 - r), (-w / 2 + r, h / 2 - r), (-w / 2 + r, -h / 2 + r), (w / 2 - r, -h / 2 + r)]
    pts = []
    for k, (cx, cy) in enumerate(corners):
        ang = np.linspace(0, np.pi / 2, 6) + k * np.pi / 2
        pts.append(np.c_[cx + r * np.cos(ang), cy + r * np.sin(ang)])
    outline, _ = _normalise(np.concatenate(pts) * [1, -1])
    tex = _procedural_texture((226, 224, 218), (246, 245, 240))
    return ObjectModel(outline, tex, _unit_from_square_tex(), "paper")


def object_model(kind: str, rng: np.random.Generator) -> ObjectModel:
    if kind == "leaf":
        return leaf_model(int(rng.integers(8)))
    return petal_model() if kind == "petal" else paper_model()


# ---------------------------------------------------------------------------------------------- camera and pose
@dataclass(frozen=True)
class Camera:
    """Pinhole at the origin, looking along +z tilted down by ``elevation``; image y down, in px."""

    focal: float
    width: int
    height: int
    elevation: float  # radians

    @property
    def rotation(self) -> np.ndarray:
        """Rows: the camera's right, up and forward directions in the world (Y up)."""
        e = self.elevation
        return np.array([[1.0, 0.0, 0.0], [0.0, np.cos(e), np.sin(e)], [0.0, -np.sin(e), np.cos(e)]])

    @property
    def intrinsics(self) -> np.ndarray:
        """Camera (x right, y up, z forward) to image px (x right, y down, origin at the corner)."""
        return np.array([[self.focal, 0, self.width / 2], [0, -self.focal, self.height / 2], [0, 0, 1.0]])


def plate_homographies(
    fall: physics.Fall, p: ClipParams, cam: Camera, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Maps from unit plate coordinates to image px at capture times ``times`` (s).

    Returns
    -------
    hs : (n, 3, 3) float64
    facing : (n,) float64
        |cos| of the angle between the plate normal and the line of sight: 1 face-on, 0 edge-on.
    """
    times = np.asarray(times, dtype=np.float64)
    pose = fall.at(p.t_start + p.rate * times)
    start = fall.at(np.array([p.t_start]))
    psi = np.radians(p.yaw_deg + p.precession_deg_s * times)[:, None]
    zero = np.zeros_like(psi)
    horizontal = np.concatenate([np.cos(psi), zero, np.sin(psi)], axis=1)  # in the fall plane
    span = np.concatenate([-np.sin(psi), zero, np.cos(psi)], axis=1)  # normal to the fall plane
    up = np.array([0.0, 1.0, 0.0])
    th = pose["theta"][:, None]
    chord = np.cos(th) * horizontal + np.sin(th) * up
    phi = np.radians(p.phi_deg)
    e1 = np.cos(phi) * chord + np.sin(phi) * span
    e2 = -np.sin(phi) * chord + np.cos(phi) * span
    half = p.size_m / 2.0  # the model's length unit; the outline's max radius is 1
    rot = cam.rotation
    origin = p.offset_m[0] * rot[0] + p.offset_m[1] * rot[1] + p.distance_m * rot[2]
    dx = (pose["x"] - start["x"][0])[:, None]
    dy = (pose["y"] - start["y"][0])[:, None]
    centre = origin + half * (dx * horizontal + dy * up)
    cols = np.stack([half * e1 @ rot.T, half * e2 @ rot.T, centre @ rot.T], axis=2)
    hs = cam.intrinsics[None] @ cols
    normal = np.cross(e1, e2)
    sight = centre / np.linalg.norm(centre, axis=1, keepdims=True)
    return hs, np.abs(np.sum(normal * sight, axis=1))


def project(hs: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """(n, 3, 3) maps and a (k, 2) outline -> (n, k, 2) image polygons."""
    pts = np.c_[outline, np.ones(len(outline))]
    q = np.einsum("nij,kj->nki", hs, pts)
    return q[..., :2] / q[..., 2:3]


# ---------------------------------------------------------------------------------------------- clip design
def _exposure_offsets(fps: float, exposure: float = EXPOSURE, samples: int = EXPOSURE_SAMPLES) -> np.ndarray:
    """Sub-sample times (s) of one exposure, centred on the frame's capture time."""
    return (np.linspace(0.0, 1.0, samples) - 0.5) * exposure / fps


def design_clip(
    name: str, kind: str, model: ObjectModel, cam: Camera, fps: float, rng: np.random.Generator,
    *, max_falls: int = 40, views_per_fall: int = 8,
) -> tuple[ClipParams, physics.Fall]:
    """Draw parameters until the whole clip stays inside the frame and the plate never turns edge-on.

    Each fall (inertia, release angle) is integrated once and tried with several views (start time, length,
    size, speed, yaw, elevation, outline orientation) before another fall is drawn.
    """
    spec = KINDS[kind]
    failed = {"outside": 0, "travel": 0, "other": 0}
    reach = 0.0  # the most any draw travelled, in the travel a clip needs
    focal_scale = cam.width / 480.0
    t_end = T_SETTLE[1] + 60.0
    tt = np.linspace(T_SETTLE[0], t_end, 2000)
    frame = np.array([cam.width, cam.height], dtype=np.float64)
    for _ in range(max_falls):
        inertia = float(rng.uniform(*spec.inertia))
        theta0 = float(rng.uniform(-0.8, 0.8))
        fall = physics.simulate(inertia=inertia, t_end=t_end, theta0=theta0)
        y = fall.at(tt)["y"]
        descent_nd = -(y[-1] - y[0]) / (tt[-1] - tt[0])  # mean descent over the periodic regime
        if descent_nd <= 0:
            continue
        for _view in range(views_per_fall):
            # 0.4-0.7 s of fall, as at the paper's 125 fps: a slower camera sees it in fewer frames
            n = int(round(int(rng.integers(CLIP_FRAMES[0], CLIP_FRAMES[1] + 1)) * min(1.0, fps / 125.0)))
            size_m = float(rng.uniform(*spec.size_m))
            px_per_unit = cam.focal * size_m / 2.0 / spec.distance_m
            # the time scale makes the clip fall at the kind's speed
            descent_px = float(rng.uniform(*spec.descent_px)) * focal_scale * 125.0 / fps
            rate = descent_px * fps / (descent_nd * px_per_unit)
            p = ClipParams(
                name=name, frames=n, inertia=inertia, theta0_rad=theta0, t_start=float(rng.uniform(*T_SETTLE)),
                rate=rate, yaw_deg=float(rng.uniform(-30, 30)), precession_deg_s=float(rng.uniform(-15, 15)),
                elevation_deg=float(rng.uniform(30, 42)), phi_deg=float(rng.uniform(0, 360)),
                size_m=size_m, distance_m=spec.distance_m, shape=model.name, offset_m=(0.0, 0.0),
            )
            if p.t_start + rate * n / fps > t_end:
                failed["other"] += 1
                continue
            cam_p = Camera(cam.focal, cam.width, cam.height, np.radians(p.elevation_deg))
            times = (np.arange(n)[:, None] / fps + _exposure_offsets(fps)[None]).ravel()
            jitter = rng.uniform(-0.5, 0.5, 2)
            for centring in range(3):  # perspective makes one shift approximate; later ones settle it
                hs, facing = plate_homographies(fall, p, cam_p, times)
                polys = project(hs, model.outline)
                lo, hi = polys.reshape(-1, 2).min(axis=0), polys.reshape(-1, 2).max(axis=0)
                if centring == 2:
                    break
                shift = frame / 2.0 - (lo + hi) / 2.0
                if centring == 0:  # place the fall at random where it fits
                    shift += jitter * np.maximum(frame - (hi - lo) - 2 * MARGIN_PX, 0.0)
                per_px = p.distance_m / cam.focal
                p = ClipParams(**{**asdict(p), "offset_m": (
                    p.offset_m[0] + shift[0] * per_px, p.offset_m[1] - shift[1] * per_px)})
            inside = (lo >= MARGIN_PX).all() and (hi <= frame - MARGIN_PX).all()
            centres = polys.mean(axis=1)
            size = np.max(polys.max(axis=1) - polys.min(axis=1))
            travel = np.sum(np.linalg.norm(np.diff(centres, axis=0), axis=1))
            if inside and facing.min() >= MIN_FACING and travel >= MIN_TRAVEL * size:
                return p, fall
            reach = max(reach, travel / (MIN_TRAVEL * size))
            failed["outside" if not inside else "travel" if travel < MIN_TRAVEL * size else "other"] += 1
    if failed["travel"] > failed["outside"] and fps > 125.0:
        # above 125 fps a clip keeps its frames and lasts less: the distance it travels falls as 1/fps
        raise InputError(
            f"fps: cannot draw a {kind} clip at {fps:g} fps: its {CLIP_FRAMES[0]}-{CLIP_FRAMES[1]} frames last at "
            f"most {CLIP_FRAMES[1] / fps:.2g} s, in which the {kind} travelled at best {reach:.0%} of the "
            f"{MIN_TRAVEL:g} times its size a clip needs; use a lower fps=N (about {max(125.0, fps * reach):.0f} "
            "or less)", parameter="fps")
    raise InputError(
        f"cannot fit a {kind} clip in a {cam.width}x{cam.height} frame; use a larger size=WxH", parameter="size")


# ---------------------------------------------------------------------------------------------- rendering
def lighting(width: int, height: int, rng: np.random.Generator, margin: int = 0) -> np.ndarray:
    """Slightly uneven light: a random gradient times a vignette. (h + 2 margin, w + 2 margin) float32 around 1.

    ``margin`` extends the grid by that many px on every side (for a shaking camera), the light unchanged.
    """
    y, x = np.mgrid[-margin:height + margin, -margin:width + margin].astype(np.float32)
    u, v = (x + 0.5) / width - 0.5, (y + 0.5) / height - 0.5
    gx, gy = rng.uniform(-0.08, 0.08, 2)
    return (1.0 + gx * u + gy * v) * (1.0 - 0.18 * (u * u + v * v))


def background_plate(
    kind: str, width: int, height: int, light: np.ndarray, rng: np.random.Generator, *,
    wall_rgb: tuple[float, float, float] | None = None, margin: int = 0,
) -> np.ndarray:
    """Monochrome wall with a few static marks, lit by ``light``. (h + 2 margin, w + 2 margin, 3) float32 RGB.

    ``wall_rgb`` paints the wall (default: the kind's blue-grey); ``margin`` as in :func:`lighting`.
    """
    rgb = KINDS[kind].background_rgb if wall_rgb is None else wall_rgb
    base = np.array(rgb, np.float32) * rng.uniform(0.92, 1.08)
    marks = np.zeros((height + 2 * margin, width + 2 * margin), np.uint8)
    for _ in range(int(rng.integers(3, 7))):
        x, y = int(rng.integers(0, width)) + margin, int(rng.integers(0, height)) + margin
        if rng.random() < 0.5:
            cv2.circle(marks, (x, y), int(rng.integers(2, 6)), 255, -1, cv2.LINE_AA)
        else:
            x2, y2 = x + int(rng.integers(-30, 30)), y + int(rng.integers(-30, 30))
            cv2.line(marks, (x, y), (x2, y2), 255, 1, cv2.LINE_AA)
    plate = base[None, None] * (1.0 - 0.35 * marks[..., None].astype(np.float32) / 255.0)
    return plate * light[..., None]


def polygon_coverage(poly: np.ndarray, w: int, h: int, *, rows: int = SUPERSAMPLE) -> np.ndarray:
    """Fraction of each pixel's area inside a polygon (even-odd rule), for a (h, w) grid at the origin.

    Each pixel row is cut into ``rows`` strips; a strip's mid-line crosses the polygon in intervals whose
    overlap with every pixel column is exact. The midpoint rule is exact for straight edges, so the only error
    is in strips that hold a vertex. (OpenCV's fillPoly includes both boundary rows and columns, which biases
    the area outward by half a sample: not usable for ground truth.)

    Parameters
    ----------
    poly : (k, 2) float, image px relative to the grid's top-left corner
    """
    p = np.asarray(poly, dtype=np.float64)
    a, b = p, np.roll(p, -1, axis=0)
    ys = (np.arange(h * rows) + 0.5) / rows
    lo, hi = np.minimum(a[:, 1], b[:, 1]), np.maximum(a[:, 1], b[:, 1])
    # crossings of every strip mid-line with every edge (half-open in y, so a vertex counts once)
    hit = (ys[None, :] >= lo[:, None]) & (ys[None, :] < hi[:, None])
    e, r = np.nonzero(hit)
    t = (ys[r] - a[e, 1]) / (b[e, 1] - a[e, 1])
    x = a[e, 0] + t * (b[e, 0] - a[e, 0])
    order = np.lexsort((x, r))
    r, x = r[order], x[order]
    row = r // rows
    sign = np.where(np.arange(len(x)) % 2 == 0, -1.0, 1.0)  # each interval adds R(xb - j) - R(xa - j)
    # R(x - j) = clip(x - j, 0, 1) is 1 left of floor(x), frac(x) at floor(x) and 0 right of it: three steps
    # in a difference array along the row, summed up by one cumsum
    x = np.clip(x, 0.0, float(w))
    fl = np.floor(x).astype(np.int64)
    frac = x - fl
    steps = np.zeros((h, w + 2), np.float64)
    np.add.at(steps, (row, np.zeros_like(fl)), sign)
    np.add.at(steps, (row, fl), sign * (frac - 1.0))
    np.add.at(steps, (row, fl + 1), -sign * frac)
    out = np.cumsum(steps, axis=1)[:, :w]
    return out / rows


def coverage(polys: np.ndarray, x0: int, y0: int, w: int, h: int) -> np.ndarray:
    """Mean coverage of (n, k, 2) polygons over a (h, w) crop at (x0, y0): anti-aliased and motion-blurred.

    Returns
    -------
    (h, w) float32 in [0, 1]
    """
    acc = np.zeros((h, w), np.float64)
    for poly in polys:
        acc += polygon_coverage(np.asarray(poly) - [x0, y0], w, h)
    return (acc / len(polys)).astype(np.float32)


# ---------------------------------------------------------------------------------------------- camera conditions
#: Keys of the per-condition generators ``default_rng([seed, i, key])``: a condition never draws from the clip's
#: own generator, so turning it on or off leaves the motion, outline, placement and the other conditions alone.
RNG_COLOR, RNG_SHADOW, RNG_FLICKER, RNG_SHAKE, RNG_INTRUDER = 1, 2, 3, 4, 5
#: ... and of the appearance: the object's pattern, the wall's texture, the cast shadow, the hard preset's mix.
RNG_OBJECT, RNG_WALL, RNG_LIGHT, RNG_MIX = 6, 7, 8, 9
REC601 = (0.299, 0.587, 0.114)
MAX_FLICKER = 0.5
#: Largest --shake; the shaken outline stays inside the frame since every shift is clipped to MARGIN_PX - 1.
MAX_SHAKE = 3.0
SHAKE_LIMIT = MARGIN_PX - 1.0



@dataclass(frozen=True)
class Conditions:
    """Real-camera conditions of a synthesis run; every one is off by default (the clean footage).

    color : colour footage with a painted wall of random hue; off: a monochrome camera (Rec.601 luminance)
    shadow : the object casts a shadow on the wall
    flicker : depth of mains flicker (fraction), plus an auto-exposure drift of up to half of it
    shake : camera shake, px (per-frame jitter plus a slow drift)
    exposure : shutter time as a fraction of the frame interval
    intruder : a hand that releases the object and leaves the frame in the first frames

    The object's and the wall's appearance (all off by default):

    texture : "none", "veins" (leaf: the scan's own veins strengthened), "stripes" or "blotches" (random, tinted)
    texture_contrast : the pattern's dark parts are 1 - this of the rest (veins: the darkest 1% of the texels, of
        their local mean); used when ``texture`` is not "none"
    tone : the object's mean albedo luminance over the wall's (0.4: 60% darker than the wall); None: its own colours
    wall_level : the wall's paint, median Rec.601 luminance in DN before the light; None: the kind's wall
    wall_texture : strength of the wall's grain, mottling, stains and (on some walls) mortar lines; 0 off
    light_angle, wall_distance, light_size : a shadow cast by geometry (deg off the camera's axis; m from the
        object to the wall where it comes closest; the light's angular diameter, deg); None: ``shadow`` draws its
        offset and softness directly
    mix : the conditions each clip draws for itself (the ``hard`` preset)
    """

    color: bool = False
    shadow: bool = False
    flicker: float = 0.0
    shake: float = 0.0
    exposure: float = EXPOSURE
    intruder: bool = False
    preset: str = "clean"
    texture: str = "none"
    texture_contrast: float = objects.TEXTURE_CONTRAST
    tone: float | None = None
    wall_level: float | None = None
    wall_texture: float = 0.0
    light_angle: float | None = None
    wall_distance: float | None = None
    light_size: float | None = None
    mix: tuple[str, ...] = ()

    @property
    def samples(self) -> int:
        """Exposure sub-samples: 5 at the default exposure, more for longer ones so the blur stays smooth."""
        return max(EXPOSURE_SAMPLES, math.ceil(round(EXPOSURE_SAMPLES * self.exposure / EXPOSURE, 9)))

    @property
    def cast(self) -> bool:
        """Whether the shadow comes from the light's geometry."""
        return self.light_angle is not None

    def record(self) -> dict:
        """capture.json's ``conditions``: the camera's, then those of the appearance that are on."""
        rec = {"preset": self.preset, "color": self.color, "shadow": self.shadow, "flicker": self.flicker,
               "shake": self.shake, "intruder": self.intruder}
        if self.texture != "none":
            rec |= {"texture": self.texture, "texture_contrast": self.texture_contrast}
        rec |= {k: getattr(self, k) for k in ("tone", "wall_level") if getattr(self, k) is not None}
        if self.wall_texture > 0:
            rec["wall_texture"] = self.wall_texture
        rec |= {k: getattr(self, k) for k in ("light_angle", "wall_distance", "light_size")
                if getattr(self, k) is not None}  # the hard preset may draw some of them per clip
        if self.mix:
            rec["mix"] = list(self.mix)
        return rec


PRESETS: dict[str, dict] = {
    "clean": {},
    "real": {"color": True, "shadow": True, "flicker": 0.06, "shake": 1.0, "exposure": 0.5},
    "hard": {"shadow": True, "flicker": 0.06, "shake": 1.0, "exposure": 0.5, "mix": objects.MIXABLE},
}


def make_conditions(
    preset: str = "clean", *, color: bool | None = None, shadow: bool | None = None, flicker: float | None = None,
    shake: float | None = None, exposure: float | None = None, intruder: bool | None = None,
    texture: str | None = None, texture_contrast: float | None = None, tone: float | None = None,
    wall_level: float | None = None, wall_texture: float | None = None, light_angle: float | None = None,
    wall_distance: float | None = None, light_size: float | None = None,
) -> Conditions:
    """The preset's conditions with every argument that is not None put over them; checks the values.

    A condition given explicitly is no longer drawn per clip by the ``hard`` preset. Any of ``light_angle``,
    ``wall_distance`` and ``light_size`` turns the shadow on and casts it by geometry, the others at their defaults
    (``synth_objects.LIGHT_ANGLE``, ``WALL_DISTANCE``, ``LIGHT_SIZE``) unless the preset draws them.
    """
    check_choice("conditions", preset, PRESETS)
    given = {"color": color, "shadow": shadow, "flicker": flicker, "shake": shake, "exposure": exposure,
             "intruder": intruder}
    looks = {"texture": texture, "texture_contrast": texture_contrast, "tone": tone, "wall_level": wall_level,
             "wall_texture": wall_texture, "light_angle": light_angle, "wall_distance": wall_distance,
             "light_size": light_size}
    given = {k: v for k, v in given.items() if v is not None}
    c = {**PRESETS[preset], **given}
    camera = {k: (float(v) if k in ("flicker", "shake", "exposure") else bool(v)) for k, v in c.items() if k != "mix"}
    looks = {k: v for k, v in looks.items() if v is not None}
    mix = tuple(k for k in c.get("mix", ()) if k not in given and k not in looks)
    checked = objects.check_looks(looks, camera, mix)  # first: a cast shadow turns the shadow on
    cond = Conditions(**camera, preset=preset, **checked)
    if mix:
        cond = replace(cond, mix=mix)
    if not 0.0 <= cond.flicker <= MAX_FLICKER:
        raise InputError(f"flicker must be a fraction from 0 to {MAX_FLICKER} (e.g. 0.06 for 6%); "
                         f"got {cond.flicker:g}", parameter="flicker")
    if not 0.0 <= cond.shake <= MAX_SHAKE:
        raise InputError(f"shake must be from 0 to {MAX_SHAKE:g} px; got {cond.shake:g}", parameter="shake")
    if not 0.0 < cond.exposure <= 1.0:
        raise InputError("exposure must be in (0, 1], the fraction of the frame interval the shutter is open; "
                         f"got {cond.exposure:g}", parameter="exposure")
    return cond


def clip_conditions(cond: Conditions, kind: str, rng: np.random.Generator) -> Conditions:
    """The conditions of one clip: what ``cond.mix`` names, drawn from ``rng`` (:func:`synth_objects.mix_draw`);
    without a shadow, no light is drawn."""
    if not cond.mix:
        return cond
    drawn = objects.mix_draw(kind, float(np.mean(KINDS[kind].size_m)), rng)
    light = ("light_angle", "wall_distance", "light_size")
    pick = {k: drawn[k] for k in cond.mix if cond.shadow or k not in light}
    return replace(cond, **pick, mix=())


def condition_rng(seed: int, index: int, key: int) -> np.random.Generator:
    return np.random.default_rng([seed, index, key])


def wall_colour(kind: str, rng: np.random.Generator) -> dict:
    """A painted wall: random hue, moderate saturation, about the luminance of the kind's wall."""
    luma = lambda c: float(np.dot(REC601, c))  # noqa: E731
    hue, sat = float(rng.uniform(0.0, 1.0)), float(rng.uniform(0.1, 0.3))
    rgb = np.array(colorsys.hsv_to_rgb(hue, sat, 1.0))
    rgb *= luma(KINDS[kind].background_rgb) * float(rng.uniform(0.85, 1.15)) / luma(rgb)
    return {"wall_rgb": [round(float(v), 3) for v in rgb], "hue_deg": round(360.0 * hue, 3),
            "saturation": round(sat, 4)}


def shadow_params(rng: np.random.Generator) -> dict:
    """Darkness 15-50%, an offset of 0-30 px in any direction, a penumbra of Gaussian sigma 0-4 px."""
    darkness = float(rng.uniform(0.15, 0.5))
    length, angle = float(rng.uniform(0.0, 30.0)), float(rng.uniform(0.0, 2 * np.pi))
    return {"darkness": round(darkness, 4),
            "offset_px": [round(length * math.cos(angle), 4), round(length * math.sin(angle), 4)],
            "softness_px": round(float(rng.uniform(0.0, 4.0)), 4)}


def flicker_gains(depth: float, frames: int, fps: float, exposure: float, rng: np.random.Generator) -> dict:
    """Per-frame gains of a lamp on AC mains (twice the mains frequency, 100 or 120 Hz), weakened by the exposure
    (|sinc(pi f T)|) and aliased by the frame rate, plus a smooth auto-exposure ramp of up to +-depth/2."""
    mains = float((100.0, 120.0)[int(rng.integers(2))])
    phase = float(rng.uniform(0.0, 2 * np.pi))
    drift = float(rng.uniform(-depth / 2, depth / 2))
    t = np.arange(frames) / fps
    ramp = -np.cos(np.pi * np.arange(frames) / max(frames - 1, 1))  # -1 .. 1, smooth
    gains = (1.0 + depth * abs(np.sinc(mains * exposure / fps)) * np.sin(2 * np.pi * mains * t + phase)
             + drift * ramp)
    return {"mains_hz": mains, "phase_rad": round(phase, 6), "drift": round(drift, 6),
            "gains": [round(float(g), 5) for g in gains]}


def shake_path(px: float, frames: int, rng: np.random.Generator) -> np.ndarray:
    """Per-frame shifts (n, 2) px of the image content: jitter (std px/2, clipped to +-px) plus a slow drift (up to
    px/2), with zero median per axis (the median camera is the truth's) and clipped to +-SHAKE_LIMIT."""
    jitter = np.clip(rng.standard_normal((frames, 2)) * (px / 2), -px, px)
    s = np.arange(frames)[:, None] / max(frames, 1)
    freq = rng.uniform(0.2, 1.0, (2, 2))  # cycles per clip: two slow components per axis
    ph = rng.uniform(0.0, 2 * np.pi, (2, 2))
    slow = np.sin(2 * np.pi * freq[0] * s + ph[0]) + 0.5 * np.sin(2 * np.pi * freq[1] * s + ph[1])
    slow /= max(np.abs(slow).max(), 1e-9)
    path = jitter + slow * rng.uniform(0.0, px / 2, 2)
    path -= np.median(path, axis=0)
    return np.round(np.clip(path, -SHAKE_LIMIT, SHAKE_LIMIT), 4)


SKIN_RGB = ((224, 172, 140), (198, 134, 100), (141, 85, 54), (92, 62, 46), (40, 40, 46))  # last: a dark glove


def hand_design(polys: np.ndarray, fps: float, offsets: np.ndarray, rng: np.random.Generator) -> dict:
    """A hand (a stadium from above the top edge down to a round tip) that lets the object go: it is in the picture
    for about the first 4-14 frames, reaching down to where the object starts, and its tip stays above the
    object's top (at most 1 px into it).

    polys : (n, s, k, 2) the object's exposure polygons, unshaken
    Returns the hand's parameters and ``tips`` (n, s): the tip's y at every exposure sample.
    """
    n = polys.shape[0]
    size = float(np.max(polys[0].reshape(-1, 2).max(axis=0) - polys[0].reshape(-1, 2).min(axis=0)))
    radius = float(rng.uniform(0.25, 0.4)) * size
    cx = float(polys[0, len(offsets) // 2, :, 0].mean() + rng.uniform(-0.4, 0.4) * size)
    dur = float(rng.uniform(8.0, 14.0))
    t0 = float(rng.uniform(-0.5, 0.1)) * dur
    touch = float(rng.uniform(-4.0, 1.0))
    rgb = np.array(SKIN_RGB[int(rng.integers(len(SKIN_RGB)))], np.float64) * rng.uniform(0.85, 1.1)
    t = np.arange(n)[:, None] + offsets[None] * fps  # frame units
    u = np.clip((t - t0) / dur, 0.0, 1.0)
    hidden = -2.0
    top = polys[..., 1].min(axis=(1, 2))  # the object's top in each frame
    tips = hidden + (top[0] + touch - hidden) * np.sin(np.pi * u)  # reaches down to where the object starts
    tips = np.minimum(tips, top[:, None] + touch)
    return {"kind": "hand", "radius_px": round(radius, 4), "x_px": round(cx, 4),
            "rgb": [round(float(v), 3) for v in rgb], "tips": tips}


def hand_polygon(cx: float, radius: float, tip: float) -> np.ndarray:
    a = np.linspace(0.0, np.pi, 25)
    arc = np.c_[cx + radius * np.cos(a), tip - radius + radius * np.sin(a)]
    top = min(tip - radius, 0.0) - 20.0
    return np.concatenate([arc, [[cx - radius, top], [cx + radius, top]]])


def _crop(polys: np.ndarray, pad: int) -> tuple[int, int, int, int]:
    pts = polys.reshape(-1, 2)
    lo = np.floor(pts.min(axis=0)).astype(int) - pad
    hi = np.ceil(pts.max(axis=0)).astype(int) + pad
    return int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])


def _paste_region(x0: int, y0: int, x1: int, y1: int, w: int, h: int) -> tuple[slice, slice, slice, slice] | None:
    """Image slices and crop slices of the part of crop [x0, x1) x [y0, y1) inside a (h, w) image."""
    xa, ya, xb, yb = max(x0, 0), max(y0, 0), min(x1, w), min(y1, h)
    if xa >= xb or ya >= yb:
        return None
    return slice(ya, yb), slice(xa, xb), slice(ya - y0, yb - y0), slice(xa - x0, xb - x0)


def render_clip(
    p: ClipParams, fall: physics.Fall, model: ObjectModel, kind: str, cam: Camera, fps: float,
    rng: np.random.Generator, cond: Conditions = Conditions(),
    cond_rng: Callable[[int], np.random.Generator] | None = None,
) -> tuple[np.ndarray, np.ndarray, dict]:
    """Frames of one clip, the exact outline at each frame's mid-exposure, and the conditions drawn for it.

    ``cond_rng(key)`` gives a condition's own generator; the clip's ``rng`` draws the same numbers whatever the
    conditions. The outlines are in the coordinates of the unshaken camera. (:func:`draw_clip` gives the frames
    one at a time instead, as ``synthesize`` encodes them.)

    Returns
    -------
    frames : (n, h, w, 3) uint8, RGB
    outlines : (n, k, 2) float64, image px
    drawn : dict, the per-clip parameters of the enabled conditions (capture.json's ``conditions``)
    """
    drawing, outlines, drawn = draw_clip(p, fall, model, kind, cam, fps, rng, cond, cond_rng)
    frames = np.empty((p.frames, cam.height, cam.width, 3), np.uint8)
    for f, frame in enumerate(drawing):
        frames[f] = frame
    return frames, outlines, drawn


def draw_clip(
    p: ClipParams, fall: physics.Fall, model: ObjectModel, kind: str, cam: Camera, fps: float,
    rng: np.random.Generator, cond: Conditions = Conditions(),
    cond_rng: Callable[[int], np.random.Generator] | None = None,
) -> tuple[Iterator[np.ndarray], np.ndarray, dict]:
    """What :func:`render_clip` gives, with the frames as an iterator that draws each when it is asked for: each
    (h, w, 3) uint8 RGB. ``drawn`` is complete once the iterator is: the intruder's frames are known only then.
    """
    if cond_rng is None:
        cond_rng = lambda key: condition_rng(0, 0, key)  # noqa: E731
    cond = clip_conditions(cond, kind, cond_rng(RNG_MIX))
    n, width, height = p.frames, cam.width, cam.height
    samples = cond.samples
    cam_p = Camera(cam.focal, width, height, np.radians(p.elevation_deg))
    offsets = _exposure_offsets(fps, cond.exposure, samples)
    times = (np.arange(n)[:, None] / fps + offsets[None]).ravel()
    hs, facing = plate_homographies(fall, p, cam_p, times)
    hs = hs.reshape(n, samples, 3, 3)
    polys = project(hs.reshape(-1, 3, 3), model.outline).reshape(n, samples, -1, 2)
    hs_mid, _ = plate_homographies(fall, p, cam_p, np.arange(n) / fps)
    outlines = project(hs_mid, model.outline)

    drawn: dict = {}
    if cond.color:
        drawn["color"] = wall_colour(kind, cond_rng(RNG_COLOR))
    if cond.shadow and not cond.cast:
        drawn["shadow"] = shadow_params(cond_rng(RNG_SHADOW))
    gains = None
    if cond.flicker > 0:
        drawn["flicker"] = flicker_gains(cond.flicker, n, fps, cond.exposure, cond_rng(RNG_FLICKER))
        gains = drawn["flicker"]["gains"]
    shifts, margin = None, 0
    if cond.shake > 0:
        shifts = shake_path(cond.shake, n, cond_rng(RNG_SHAKE))
        drawn["shake"] = {"shifts_px": shifts.tolist()}
        margin = int(np.ceil(np.abs(shifts).max())) + 3
    hand = None
    if cond.intruder:
        hand = hand_design(polys, fps, offsets, cond_rng(RNG_INTRUDER))

    light = lighting(width, height, rng, margin)
    plate = background_plate(kind, width, height, light, rng, margin=margin,
                             wall_rgb=tuple(drawn["color"]["wall_rgb"]) if cond.color else None)
    plate, model, cast = _appearance(p, model, kind, cam_p, cond, cond_rng, drawn, plate, light, hs, hs_mid)
    if shifts is not None:
        plate_light = np.dstack([plate, light]).astype(np.float32)
    shade = 0.82 + 0.18 * facing.reshape(n, samples).mean(axis=1)
    frames = _frames(n, width, height, polys, hs_mid, model, cond, drawn, plate, light,
                     plate_light if shifts is not None else None, shifts, margin, shade, gains, hand, rng, cast)
    return frames, outlines, drawn


def _appearance(p: ClipParams, model: ObjectModel, kind: str, cam: Camera, cond: Conditions,
                cond_rng: Callable[[int], np.random.Generator], drawn: dict, plate: np.ndarray, light: np.ndarray,
                hs: np.ndarray, hs_mid: np.ndarray) -> tuple[np.ndarray, ObjectModel, dict | None]:
    """The wall's texture and level, the object's pattern and tone, and a shadow cast by geometry, each from its
    own generator; records what it drew in ``drawn``. Returns the plate, the object and the cast shadow (or None).
    """
    if cond.wall_texture > 0:
        factor, drawn["wall"] = objects.wall_texture_map(*plate.shape[:2], cond.wall_texture, cond_rng(RNG_WALL),
                                                         colour=cond.color)
        plate = plate * factor
    paint = float(np.median(objects.luma(plate / light[..., None])))  # the wall's typical paint, before light
    if cond.wall_level is not None:
        plate = plate * np.float32(cond.wall_level / paint)
        paint = cond.wall_level
    if cond.wall_level is not None or cond.wall_texture > 0:
        drawn["wall"] = {"level": round(paint, 4), **drawn.get("wall", {})}
    if cond.texture != "none" or cond.tone is not None:
        tex, drawn["object"] = objects.dress_object(
            model.texture, model.outline, model.unit_from_tex, kind=kind, texture=cond.texture,
            contrast=cond.texture_contrast, tone=cond.tone, wall_luma=paint,
            px_per_unit=cam.focal * p.size_m / 2.0 / p.distance_m, rng=cond_rng(RNG_OBJECT))
        model = replace(model, texture=tex)
    cast = _cast_shadow(model, cam, cond, cond_rng(RNG_LIGHT), drawn, hs, hs_mid) if cond.cast else None
    return plate, model, cast


def _cast_shadow(model: ObjectModel, cam: Camera, cond: Conditions, rng: np.random.Generator, drawn: dict,
                 hs: np.ndarray, hs_mid: np.ndarray) -> dict:
    """The shadow of :func:`synth_objects.shadow_geometry`: its exposure polygons (n, s, k, 2) and per-frame disc
    kernels for drawing, and its record (``drawn["shadow"]``): each frame's offset of the shadow's centroid from
    the object's, its penumbra and gap, with their medians as ``offset_px`` and ``softness_px`` (the disc's std)."""
    to_cam = np.linalg.inv(cam.intrinsics)
    pts = np.c_[model.outline, np.ones(len(model.outline))]
    g = objects.shadow_geometry(np.einsum("nsij,kj->nski", to_cam @ hs, pts),
                                np.einsum("nij,kj->nki", to_cam @ hs_mid, pts), cam.intrinsics,
                                angle_deg=cond.light_angle, distance_m=cond.wall_distance, size_deg=cond.light_size,
                                rng=rng)
    centre = lambda q: np.array(polygon_moments(q)[1:3])  # noqa: E731
    offsets = np.array([centre(s) - centre(o) for s, o in zip(g["mid"], project(hs_mid, model.outline), strict=True)])
    r4 = lambda a: np.round(np.asarray(a, np.float64), 4).tolist()  # noqa: E731
    drawn["shadow"] = {
        "darkness": round(g["darkness"], 4), "offset_px": r4(np.median(offsets, axis=0)),
        "softness_px": round(float(np.median(g["penumbra_px"])) / 4.0, 4), "light_angle_deg": cond.light_angle,
        "light_azimuth_deg": round(g["azimuth_deg"], 4), "light_size_deg": cond.light_size,
        "wall_distance_m": cond.wall_distance, "offsets_px": r4(offsets), "penumbra_px": r4(g["penumbra_px"]),
        "gaps_m": r4(g["gaps_m"])}
    return {"polys": g["polys"], "darkness": drawn["shadow"]["darkness"],
            "kernels": [objects.disc_kernel(d) for d in g["penumbra_px"]]}


def _darken(img: np.ndarray, spoly: np.ndarray, pad: int, darkness: float,
            blur: Callable[[np.ndarray], np.ndarray] | None) -> None:
    """Multiply the wall under a shadow's (s, k, 2) exposure polygons by 1 - darkness x its blurred coverage."""
    height, width = img.shape[:2]
    x0, y0, x1, y1 = _crop(spoly, pad)
    region = _paste_region(x0, y0, x1, y1, width, height)
    if region:
        cov = coverage(spoly, x0, y0, x1 - x0, y1 - y0)
        if blur is not None:
            cov = blur(cov)
        iy, ix, cy, cx = region
        img[iy, ix] *= (1.0 - darkness * cov[cy, cx])[..., None]


def _frames(n: int, width: int, height: int, polys: np.ndarray, hs_mid: np.ndarray, model: ObjectModel,
            cond: Conditions, drawn: dict, plate: np.ndarray, light: np.ndarray, plate_light: np.ndarray | None,
            shifts: np.ndarray | None, margin: int, shade: np.ndarray, gains: np.ndarray | None, hand: dict | None,
            rng: np.random.Generator, cast: dict | None = None) -> Iterator[np.ndarray]:
    """The frames of :func:`draw_clip`, drawn one at a time, in order (the noise comes from ``rng`` in that order)."""
    hand_frames = []
    for f in range(n):
        poly_f, shift = polys[f], np.zeros(2)
        plate_f, light_f = plate, light
        if shifts is not None:  # the whole scene moves by the shift: the plate is warped, polygons are moved
            shift = shifts[f]
            a = np.array([[1.0, 0.0, shift[0] - margin], [0.0, 1.0, shift[1] - margin]])
            warped = cv2.warpAffine(plate_light, a, (width, height), flags=cv2.INTER_CUBIC,
                                    borderMode=cv2.BORDER_REPLICATE)
            plate_f, light_f = warped[..., :3], warped[..., 3]
            poly_f = poly_f + shift
        img = plate_f.copy()
        if cond.shadow and cast is None:  # darkens the wall only, the same factor in every channel
            sh = drawn["shadow"]
            sigma = sh["softness_px"]
            blur = (lambda c, s=sigma: cv2.GaussianBlur(c, (0, 0), s, borderType=cv2.BORDER_CONSTANT)) \
                if sigma > 0 else None
            _darken(img, poly_f + sh["offset_px"], int(np.ceil(4 * sigma)) + 2, sh["darkness"], blur)
        elif cast is not None:  # the same, at the shadow's own place, its penumbra a disc
            k = cast["kernels"][f]
            blur = None if k is None else (lambda c, k=k: cv2.filter2D(c, -1, k, borderType=cv2.BORDER_CONSTANT))
            _darken(img, cast["polys"][f] + shift, 2 + (0 if k is None else k.shape[0] // 2), cast["darkness"], blur)
        lo = np.floor(poly_f.reshape(-1, 2).min(axis=0)).astype(int) - 2
        hi = np.ceil(poly_f.reshape(-1, 2).max(axis=0)).astype(int) + 2
        x0, y0 = max(lo[0], 0), max(lo[1], 0)
        x1, y1 = min(hi[0], width), min(hi[1], height)
        w, h = x1 - x0, y1 - y0
        alpha = coverage(poly_f, x0, y0, w, h)[..., None]
        # texture: OpenCV pixel centres are integers, ours are at +0.5
        to_crop = np.array([[1.0, 0, -x0 - 0.5 + shift[0]], [0, 1.0, -y0 - 0.5 + shift[1]], [0, 0, 1.0]])
        h_tex = to_crop @ hs_mid[f] @ model.unit_from_tex
        colour = cv2.warpPerspective(model.texture, h_tex, (w, h), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REPLICATE)
        colour = colour * (shade[f] * light_f[y0:y1, x0:x1, None])
        img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1.0 - alpha) + colour * alpha
        if hand is not None and hand["tips"][f].max() > 0:
            hpolys = np.stack([hand_polygon(hand["x_px"], hand["radius_px"], tip) for tip in hand["tips"][f]])
            hpolys = hpolys + shift
            x0, y0, x1, y1 = _crop(hpolys, 2)
            region = _paste_region(x0, y0, x1, y1, width, height)
            if region:
                iy, ix, cy, cx = region
                ha = coverage(hpolys, x0, y0, x1 - x0, y1 - y0)[cy, cx][..., None]
                if ha.max() > 0:
                    hand_frames.append(f)
                hc = np.array(hand["rgb"], np.float32) * light_f[iy, ix, None]
                img[iy, ix] = img[iy, ix] * (1.0 - ha) + hc * ha
        if gains is not None:
            img *= float(gains[f])
        if cond.color:
            sigma = np.sqrt(0.8 + 0.012 * img)  # read noise plus shot noise, in DN
            img += rng.standard_normal(img.shape, dtype=np.float32) * sigma
            frame = np.clip(img + 0.5, 0, 255).astype(np.uint8)
        else:  # a monochrome sensor: one plane of luminance, one plane of noise
            y = img[..., 0] * np.float32(REC601[0]) + img[..., 1] * np.float32(REC601[1]) \
                + img[..., 2] * np.float32(REC601[2])
            y += rng.standard_normal(y.shape, dtype=np.float32) * np.sqrt(0.8 + 0.012 * y)
            frame = np.repeat(np.clip(y + 0.5, 0, 255).astype(np.uint8)[..., None], 3, axis=2)
        del img
        if f == n - 1 and hand is not None:  # before the last frame is handed over: the caller may stop there
            drawn["intruder"] = {k: v for k, v in hand.items() if k != "tips"} | {"frames": hand_frames}
        yield frame


# ---------------------------------------------------------------------------------------------- the command
#: The smallest frame side: a clip's margins and a leaf of the smallest size must fit.
MIN_SIDE = 64
#: The largest: 4096 px (4K) a side; a clip of such frames already holds about 4 GB while it is drawn.
MAX_SIDE = 4096


#: What drawing a clip holds at its peak, bytes a frame pixel (the plate, the light, the frame being drawn in
#: float32, the noise) over ``DRAW_BASE_BYTES`` (the clip's design, its polygons), besides its encoder: peak RSS
#: measured at 480x420 to 2048x1792, 96 a pixel with no condition and 134-144 with every one, and 9 MiB over that
#: at 480x420 (`bench/memory_estimates.py` measures it again).
DRAW_BYTES_PER_PIXEL = 160
DRAW_BASE_BYTES = 16 * 2**20


def synth_memory(size: tuple[int, int], *, codec: str = "h264", jobs: int = 1) -> list[Need]:
    """What ``jobs`` processes drawing and encoding clips of ``size`` (width, height) with ``codec`` hold at their
    peak: each draws one clip, a frame at a time, into its own encoder."""
    pixels = int(size[0]) * int(size[1])
    grows = "jobs" if jobs > 1 else "size"
    return [Need(f"drawing on {jobs} process{'es' if jobs > 1 else ''}",
                 jobs * (DRAW_BASE_BYTES + DRAW_BYTES_PER_PIXEL * pixels), grows),
            Need(f"{jobs} {codec} encoder{'s' if jobs > 1 else ''}", jobs * video.encoder_memory(size, codec), grows)]


def check_memory(size: tuple[int, int], *, codec: str = "h264", jobs: int = 1, where: str | Path = "synth") -> int:
    """Bytes :func:`synth_memory` adds up to, or an InputError naming ``where`` with the figure and the option that
    brings it under the limit: fewer ``jobs`` when that is enough, else a smaller ``size`` (with the largest of each
    that fits)."""
    width, height = size

    def at(h: int) -> tuple[int, int]:  # an even size of this aspect, h px high at most
        h = h // 2 * 2
        return max(2, round(h * width / height / 2) * 2), h

    def remedy(needs: list[Need]) -> tuple[str, str | None]:
        if jobs > 1 and (j := largest(lambda j: fits(synth_memory(size, codec=codec, jobs=j)), 1, jobs - 1)):
            return f"use fewer jobs=N (at most {j})", "jobs"
        h = largest(lambda h: fits(synth_memory(at(h), codec=codec)), MIN_SIDE, height - 1)
        if h:
            return "use a smaller size=WxH (at most about {}x{} at this aspect)".format(*at(h)), "size"
        return "use a smaller size=WxH", "size"

    return memory.check(synth_memory(size, codec=codec, jobs=jobs), remedy=remedy,
                        what=f"{where}: clips of {width}x{height}, {jobs} at a time,")


def truth_sequence(name: str, file: str, outlines: np.ndarray, size: tuple[int, int]) -> dict:
    """The truth of one clip, a features ``sequences[]`` entry, from its exact outlines ((n, k, 2) image px)."""
    feats = [polygon_features(o) for o in outlines]
    per_frame = {k: np.array([f[k] for f in feats]) for k in MEASURED}
    return sequence_record(name, file, size, np.arange(len(outlines)), per_frame)


def _truth_document(sequences: list[dict], fps: float, kind: str, cam: Camera, generator: str) -> dict:
    return {"format": "leafusd.features", "version": 1, "fps": fps, "pixel_size": KINDS[kind].distance_m / cam.focal,
            "generator": generator, "sequences": sequences}


def clip_frames(
    i: int, *, seed: int = 0, fps: float = 125.0, size: tuple[int, int] = (480, 420), kind: str = "leaf",
    conditions: Conditions = Conditions(),
) -> tuple[np.ndarray, np.ndarray, dict, dict]:
    """Design and render clip ``i`` of ``seed`` without writing it.

    Returns
    -------
    frames : (n, h, w, 3) uint8 RGB; outlines : (n, k, 2) truth outlines, px; params : the clip's capture.json
    entry (with its ``conditions``); the truth sequence (a features ``sequences[]`` entry)
    """
    check_choice("kind", kind, KINDS)
    objects.check_texture(conditions.texture, kind)
    width, height = size
    cam = Camera(FOCAL_PX_480 * width / 480.0, width, height, 0.0)
    return _clip(i, seed, kind, cam, fps, conditions, video.CODECS["h264"][1])


def _clip(i: int, seed: int, kind: str, cam: Camera, fps: float, cond: Conditions, suffix: str) -> tuple:
    drawing, outlines, params, seq = _drawing(i, seed, kind, cam, fps, cond, suffix)
    frames = np.empty((len(outlines), cam.height, cam.width, 3), np.uint8)
    for f, frame in enumerate(drawing):
        frames[f] = frame
    return frames, outlines, params(), seq


def _drawing(i: int, seed: int, kind: str, cam: Camera, fps: float, cond: Conditions, suffix: str) -> tuple:
    """Clip ``i`` designed, its frames still to draw: (frames iterator, outlines, params(), truth sequence), where
    ``params()`` gives the capture.json entry once the frames have all been drawn."""
    rng = np.random.default_rng([seed, i])
    name = f"clip_{i:03d}"
    model = object_model(kind, rng)
    p, fall = design_clip(name, kind, model, cam, fps, rng)
    frames, outlines, drawn = draw_clip(p, fall, model, kind, cam, fps, rng, cond,
                                        lambda key: condition_rng(seed, i, key))

    def params() -> dict:
        return {**asdict(p), "offset_m": list(p.offset_m), "conditions": drawn}

    return frames, outlines, params, truth_sequence(name, name + suffix, outlines, (cam.width, cam.height))


def _make_clip(job: tuple) -> tuple[dict, dict]:
    """Design and render clip ``i``, each frame encoded as it is drawn; returns its truth sequence and its
    parameters."""
    out, i, seed, kind, cam, fps, codec, cond = job
    suffix = video.CODECS[codec][1]
    frames, _, params, seq = _drawing(i, seed, kind, cam, fps, cond, suffix)
    video.write_video(out / seq["source"], frames, fps, codec=codec)
    return seq, params()


def truth_features(
    *, clips: int, seed: int = 0, fps: float = 125.0, size: tuple[int, int] = (480, 420), kind: str = "leaf"
) -> dict:
    """The truth document that :func:`synthesize` would write, without rendering or encoding any frame.

    Fast (the falling-plate model and the outline only), for tests and benchmarks of the later stages.
    """
    check_choice("kind", kind, KINDS)
    width, height = size
    cam = Camera(FOCAL_PX_480 * width / 480.0, width, height, 0.0)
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
    return _truth_document(sequences, fps, kind, cam, f"leafusd synth {__version__} (truth only)")


def _prepare_folder(out: Path, *, force: bool) -> Path:
    """Refuse a folder that holds footage unless ``force`` (then remove that footage), create it, and remove what a
    killed run left."""
    old = sorted(p for p in out.glob("*") if p.is_file() and (p.name.startswith("clip_") or p.name in
                                                              ("truth.json", "capture.json"))) if out.is_dir() else []
    if old and not force:
        shown = ", ".join(p.name for p in old[:4]) + (f" and {len(old) - 4} more" if len(old) > 4 else "")
        raise InputError(f"{out}: already holds footage ({shown}); pass force=True to overwrite it",
                         parameter="force")
    try:
        out.mkdir(parents=True, exist_ok=True)
        for p in old:
            p.unlink()
    except OSError as e:
        raise InputError(f"{out}: cannot prepare the output folder ({e.strerror})") from None
    # what a killed run left, of any clip count and codec: its writers' temporary files, which nobody holds now
    stems = {m.group(1) for e in out.iterdir() if (m := re.match(r"\.(clip_\d{3,})\.", e.name))}
    for suffix in {s for _, s in video.CODECS.values()}:
        atomic.remove_stale([out / f"{stem}{suffix}" for stem in stems], suffix=suffix)
    atomic.remove_stale([out / "truth.json", out / "capture.json"])
    return out


def synthesize(
    out_dir: str | Path, *, clips: int = 70, seed: int = 0, fps: float = 125.0, size: tuple[int, int] = (480, 420),
    kind: str = "leaf", codec: str = "h264", jobs: int = 1, progress: Callable[[int, int], None] | None = None,
    conditions: str = "clean", color: bool | None = None, shadow: bool | None = None, flicker: float | None = None,
    shake: float | None = None, exposure: float | None = None, intruder: bool | None = None, force: bool = False,
    texture: str | None = None, texture_contrast: float | None = None, tone: float | None = None,
    wall_level: float | None = None, wall_texture: float | None = None, light_angle: float | None = None,
    wall_distance: float | None = None, light_size: float | None = None,
) -> dict:
    """Write ``clips`` video clips, ``truth.json`` and ``capture.json`` into ``out_dir``.

    A folder that already holds footage (``clip_*`` files, truth.json, capture.json) is refused unless ``force``,
    which removes that footage first, so no stale clip is left beside a new truth.json.

    Clip ``i`` depends only on ``(seed, i)``: the same seed gives the same clips whatever their count.

    ``conditions`` is a preset ("clean": none; "real": colour, shadow, flicker 0.06, shake 1 px, exposure 0.5;
    "hard": real's shadow, flicker, shake and exposure, and every clip draws its own camera (colour or grey),
    texture, tone, wall and light, see :func:`synth_objects.mix_draw`); every other condition argument that is not
    None overrides it (see :class:`Conditions`, which also says what the appearance options ``texture``,
    ``texture_contrast``, ``tone``, ``wall_level``, ``wall_texture``, ``light_angle``, ``wall_distance`` and
    ``light_size`` do). No condition changes the motion or the truth: each draws from its own generator.

    Returns
    -------
    The truth document (leafusd.features).
    """
    check_choice("kind", kind, KINDS)
    check_choice("codec", codec, video.CODECS)
    cond = make_conditions(conditions, color=color, shadow=shadow, flicker=flicker, shake=shake, exposure=exposure,
                           intruder=intruder, texture=texture, texture_contrast=texture_contrast, tone=tone,
                           wall_level=wall_level, wall_texture=wall_texture, light_angle=light_angle,
                           wall_distance=wall_distance, light_size=light_size)
    objects.check_texture(cond.texture, kind)
    if clips < 1:
        raise InputError(f"clips must be at least 1; got {clips}", parameter="clips")
    jobs = check_jobs(jobs)
    if not (np.isfinite(fps) and fps >= MIN_FPS):
        raise InputError(f"fps must be a number of at least {MIN_FPS:g} (the shortest clip then gets the two frames "
                         f"its truth needs); got {fps}", parameter="fps")
    width, height = size
    if width < MIN_SIDE or height < MIN_SIDE:
        raise InputError(f"size must be at least {MIN_SIDE}x{MIN_SIDE} px; got {width}x{height}", parameter="size")
    if width > MAX_SIDE or height > MAX_SIDE:
        raise InputError(f"size must be at most {MAX_SIDE}x{MAX_SIDE} px; got {width}x{height}", parameter="size")
    if codec == "h264" and (width % 2 or height % 2):
        raise InputError(f"size {width}x{height}: H.264 (4:2:0) needs an even width and height; use an even size or "
                         "the lossless ffv1 codec", parameter="size")
    if seed < 0:
        raise InputError(f"seed must be a non-negative integer; got {seed}", parameter="seed")
    check_memory(size, codec=codec, jobs=min(jobs, clips), where=out_dir)
    out = _prepare_folder(Path(out_dir), force=force)
    cam = Camera(FOCAL_PX_480 * width / 480.0, width, height, 0.0)
    work = [(out, i, seed, kind, cam, fps, codec, cond) for i in range(clips)]
    results = list(ordered_map(_make_clip, work, jobs=jobs, progress=progress))
    sequences = [r[0] for r in results]
    params = [r[1] for r in results]
    truth = _truth_document(sequences, fps, kind, cam, f"leafusd synth {__version__}")
    pixel_size = truth["pixel_size"]
    jsonio.write(out / "truth.json", truth, "leafusd.features")
    capture = {"format": "leafusd.capture", "version": 1, "fps": fps, "frame_size": [width, height],
               "pixel_size": pixel_size, "kind": kind, "seed": seed, "codec": codec,
               "generator": f"leafusd synth {__version__}", "exposure": cond.exposure,
               "conditions": cond.record(), "clips": params}
    jsonio.write(out / "capture.json", capture, "leafusd.capture")
    return truth
