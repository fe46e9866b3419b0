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

from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from functools import cache
from pathlib import Path

import cv2
import numpy as np

from . import __version__, physics
from .errors import InputError, check_choice
from .exchange import jsonio, video
from .features import polygon_features, polygon_moments, sequence_record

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
def _exposure_offsets(fps: float) -> np.ndarray:
    return (np.linspace(0.0, 1.0, EXPOSURE_SAMPLES) - 0.5) * EXPOSURE / fps


def design_clip(
    name: str, kind: str, model: ObjectModel, cam: Camera, fps: float, rng: np.random.Generator,
    *, max_falls: int = 40, views_per_fall: int = 8,
) -> tuple[ClipParams, physics.Fall]:
    """Draw parameters until the whole clip stays inside the frame and the plate never turns edge-on.

    Each fall (inertia, release angle) is integrated once and tried with several views (start time, length,
    size, speed, yaw, elevation, outline orientation) before another fall is drawn.
    """
    spec = KINDS[kind]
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
            n = int(rng.integers(50, 91))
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
    raise InputError(
        f"cannot fit a {kind} clip in a {cam.width}x{cam.height} frame; use a larger --size")


# ---------------------------------------------------------------------------------------------- rendering
def lighting(width: int, height: int, rng: np.random.Generator) -> np.ndarray:
    """Slightly uneven light: a random gradient times a vignette. (h, w) float32 around 1."""
    y, x = np.mgrid[0:height, 0:width].astype(np.float32)
    u, v = (x + 0.5) / width - 0.5, (y + 0.5) / height - 0.5
    gx, gy = rng.uniform(-0.08, 0.08, 2)
    return (1.0 + gx * u + gy * v) * (1.0 - 0.18 * (u * u + v * v))


def background_plate(kind: str, width: int, height: int, light: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Monochrome wall with a few static marks, lit by ``light``. (h, w, 3) float32 RGB."""
    base = np.array(KINDS[kind].background_rgb, np.float32) * rng.uniform(0.92, 1.08)
    marks = np.zeros((height, width), np.uint8)
    for _ in range(int(rng.integers(3, 7))):
        x, y = int(rng.integers(0, width)), int(rng.integers(0, height))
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


def render_clip(
    p: ClipParams, fall: physics.Fall, model: ObjectModel, kind: str, cam: Camera, fps: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Frames of one clip and the exact outline at each frame's mid-exposure.

    Returns
    -------
    frames : (n, h, w, 3) uint8, RGB
    outlines : (n, k, 2) float64, image px
    """
    cam_p = Camera(cam.focal, cam.width, cam.height, np.radians(p.elevation_deg))
    offsets = _exposure_offsets(fps)
    times = (np.arange(p.frames)[:, None] / fps + offsets[None]).ravel()
    hs, facing = plate_homographies(fall, p, cam_p, times)
    hs = hs.reshape(p.frames, EXPOSURE_SAMPLES, 3, 3)
    polys = project(hs.reshape(-1, 3, 3), model.outline).reshape(p.frames, EXPOSURE_SAMPLES, -1, 2)
    hs_mid, _ = plate_homographies(fall, p, cam_p, np.arange(p.frames) / fps)
    outlines = project(hs_mid, model.outline)
    light = lighting(cam.width, cam.height, rng)
    plate = background_plate(kind, cam.width, cam.height, light, rng)
    shade = 0.82 + 0.18 * facing.reshape(p.frames, EXPOSURE_SAMPLES).mean(axis=1)
    frames = np.empty((p.frames, cam.height, cam.width, 3), np.uint8)
    for f in range(p.frames):
        lo = np.floor(polys[f].reshape(-1, 2).min(axis=0)).astype(int) - 2
        hi = np.ceil(polys[f].reshape(-1, 2).max(axis=0)).astype(int) + 2
        x0, y0 = max(lo[0], 0), max(lo[1], 0)
        x1, y1 = min(hi[0], cam.width), min(hi[1], cam.height)
        w, h = x1 - x0, y1 - y0
        alpha = coverage(polys[f], x0, y0, w, h)[..., None]
        # texture: OpenCV pixel centres are integers, ours are at +0.5
        to_crop = np.array([[1.0, 0, -x0 - 0.5], [0, 1.0, -y0 - 0.5], [0, 0, 1.0]])
        h_tex = to_crop @ hs_mid[f] @ model.unit_from_tex
        colour = cv2.warpPerspective(model.texture, h_tex, (w, h), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REPLICATE)
        colour = colour * (shade[f] * light[y0:y1, x0:x1, None])
        img = plate.copy()
        img[y0:y1, x0:x1] = plate[y0:y1, x0:x1] * (1.0 - alpha) + colour * alpha
        sigma = np.sqrt(0.8 + 0.012 * img)  # read noise plus shot noise, in DN
        img += rng.standard_normal(img.shape, dtype=np.float32) * sigma
        frames[f] = np.clip(img + 0.5, 0, 255).astype(np.uint8)
    return frames, outlines


# ---------------------------------------------------------------------------------------------- the command
def parse_size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise InputError(f"--size must look like 480x420; got {text!r}") from None
    if w < 64 or h < 64:
        raise InputError(f"--size must be at least 64x64; got {text!r}")
    return w, h


def truth_sequence(name: str, file: str, outlines: np.ndarray, size: tuple[int, int]) -> dict:
    """The truth of one clip, a features ``sequences[]`` entry, from its exact outlines ((n, k, 2) image px)."""
    feats = [polygon_features(o) for o in outlines]
    per_frame = {k: np.array([f[k] for f in feats]) for k in ("cx", "cy", "theta", "l1", "l2", "elongation")}
    return sequence_record(name, file, size, np.arange(len(outlines)), per_frame)


def _truth_document(sequences: list[dict], fps: float, kind: str, cam: Camera, generator: str) -> dict:
    return {"format": "leafusd.features", "version": 1, "fps": fps, "pixel_size": KINDS[kind].distance_m / cam.focal,
            "generator": generator, "sequences": sequences}


def _make_clip(job: tuple) -> tuple[dict, dict]:
    """Design, render and write clip ``i``; returns its truth sequence and its parameters."""
    out, i, seed, kind, cam, fps, codec = job
    rng = np.random.default_rng([seed, i])
    name = f"clip_{i:03d}"
    file = name + video.CODECS[codec][1]
    model = object_model(kind, rng)
    p, fall = design_clip(name, kind, model, cam, fps, rng)
    frames, outlines = render_clip(p, fall, model, kind, cam, fps, rng)
    video.write_video(out / file, frames, fps, codec=codec)
    return truth_sequence(name, file, outlines, (cam.width, cam.height)), {**asdict(p), "offset_m": list(p.offset_m)}


def truth_features(
    *, clips: int, seed: int = 0, fps: float = 125.0, size: tuple[int, int] = (480, 420), kind: str = "leaf"
) -> dict:
    """The truth document that :func:`synthesize` would write, without rendering or encoding any frame.

    Fast (the falling-plate model and the outline only), for tests and benchmarks of the later stages.
    """
    check_choice("--kind", kind, KINDS)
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


def synthesize(
    out_dir: str | Path, *, clips: int = 70, seed: int = 0, fps: float = 125.0, size: tuple[int, int] = (480, 420),
    kind: str = "leaf", codec: str = "h264", jobs: int = 1, progress: Callable[[int, int], None] | None = None,
) -> dict:
    """Write ``clips`` video clips, ``truth.json`` and ``capture.json`` into ``out_dir``.

    Clip ``i`` depends only on ``(seed, i)``: the same seed gives the same clips whatever their count.

    Returns
    -------
    The truth document (leafusd.features).
    """
    check_choice("--kind", kind, KINDS)
    check_choice("--codec", codec, video.CODECS)
    if clips < 1:
        raise InputError(f"--clips must be at least 1; got {clips}")
    if not fps > 0:
        raise InputError(f"--fps must be > 0; got {fps}")
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{out}: cannot create the output folder ({e.strerror})") from None
    width, height = size
    if codec == "h264" and (width % 2 or height % 2):
        raise InputError(f"--size {width}x{height}: H.264 (4:2:0) needs an even width and height; "
                         "use an even size or --codec ffv1")
    if seed < 0:
        raise InputError(f"--seed must be a non-negative integer; got {seed}")
    cam = Camera(FOCAL_PX_480 * width / 480.0, width, height, 0.0)
    work = [(out, i, seed, kind, cam, fps, codec) for i in range(clips)]
    results = []
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            for n, r in enumerate(pool.map(_make_clip, work), 1):
                results.append(r)
                if progress:
                    progress(n, clips)
    else:
        for n, w in enumerate(work, 1):
            results.append(_make_clip(w))
            if progress:
                progress(n, clips)
    sequences = [r[0] for r in results]
    params = [r[1] for r in results]
    truth = _truth_document(sequences, fps, kind, cam, f"leafusd synth {__version__}")
    pixel_size = truth["pixel_size"]
    jsonio.write(out / "truth.json", truth, "leafusd.features")
    capture = {"format": "leafusd.capture", "version": 1, "fps": fps, "frame_size": [width, height],
               "pixel_size": pixel_size, "kind": kind, "seed": seed, "codec": codec,
               "generator": f"leafusd synth {__version__}", "clips": params}
    jsonio.write(out / "capture.json", capture, "leafusd.capture")
    return truth
