"""The frames of a clip: the lit wall, the object's texture warped under its exact coverage, shaded and
motion-blurred, each condition drawn over it, and sensor noise."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, replace

import cv2
import numpy as np

from .. import physics
from ..features import polygon_moments
from . import appearance
from .camera import Camera, plate_homographies, project
from .conditions import (
    CLEAN,
    REC601,
    RNG_COLOR,
    RNG_FLICKER,
    RNG_INTRUDER,
    RNG_LIGHT,
    RNG_MIX,
    RNG_OBJECT,
    RNG_SHADOW,
    RNG_SHAKE,
    RNG_WALL,
    Conditions,
    clip_conditions,
    condition_rng,
    flicker_gains,
    hand_design,
    hand_polygon,
    shadow_params,
    shake_path,
    wall_colour,
)
from .design import exposure_offsets
from .models import ObjectModel
from .params import KINDS, ClipParams
from .raster import coverage, crop_box, paste_region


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

def render_clip(
    p: ClipParams, fall: physics.Fall, model: ObjectModel, kind: str, cam: Camera, fps: float,
    rng: np.random.Generator, cond: Conditions = CLEAN,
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


@dataclass(frozen=True)
class Pose:
    """Where the object is over a clip of n frames, s exposure sub-samples each (the unshaken camera).

    hs : (n, s, 3, 3) float64, plate coordinates to image px at every sub-sample
    polys : (n, s, k, 2) float64, the outline at every sub-sample, image px
    hs_mid : (n, 3, 3) float64, the maps at each frame's mid-exposure (the truth's, and the texture's)
    shade : (n,) float64, the light the face turns to the camera: 0.82 edge-on to 1 face-on
    """

    hs: np.ndarray
    polys: np.ndarray
    hs_mid: np.ndarray
    shade: np.ndarray


@dataclass(frozen=True)
class Wall:
    """The lit wall before anything is drawn on it, ``margin`` px wider on every side for a shaking camera.

    plate : (h + 2 margin, w + 2 margin, 3) float32 RGB; light : (h + 2 margin, w + 2 margin) float32
    plate_light : (h + 2 margin, w + 2 margin, 4) float32, the two stacked to be warped together when the camera
        shakes, else None
    """

    plate: np.ndarray
    light: np.ndarray
    margin: int = 0
    plate_light: np.ndarray | None = None


@dataclass(frozen=True)
class Effects:
    """What the conditions put on the frames besides the wall's and the object's appearance.

    color : a colour sensor; else a monochrome one
    shadow : an offset shadow (``darkness``, ``offset_px``, ``softness_px``), or None
    cast : a shadow cast by geometry (:func:`_cast_shadow`), or None
    shifts : (n, 2) float64, the camera's shake, px, or None
    gains : (n,) flicker gains, or None
    hand : the intruding hand (:func:`hand_design`), or None
    """

    color: bool = False
    shadow: dict | None = None
    cast: dict | None = None
    shifts: np.ndarray | None = None
    gains: Sequence[float] | None = None
    hand: dict | None = None


def draw_clip(
    p: ClipParams, fall: physics.Fall, model: ObjectModel, kind: str, cam: Camera, fps: float,
    rng: np.random.Generator, cond: Conditions = CLEAN,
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
    offsets = exposure_offsets(fps, cond.exposure, samples)
    times = (np.arange(n)[:, None] / fps + offsets[None]).ravel()
    hs, facing = plate_homographies(fall, p, cam_p, times)
    hs = hs.reshape(n, samples, 3, 3)
    polys = project(hs.reshape(-1, 3, 3), model.outline).reshape(n, samples, -1, 2)
    hs_mid, _ = plate_homographies(fall, p, cam_p, np.arange(n) / fps)
    outlines = project(hs_mid, model.outline)
    pose = Pose(hs, polys, hs_mid, 0.82 + 0.18 * facing.reshape(n, samples).mean(axis=1))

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
    wall, model, cast = _appearance(p, model, kind, cam_p, cond, cond_rng, drawn, Wall(plate, light, margin), pose)
    if shifts is not None:
        wall = replace(wall, plate_light=np.dstack([wall.plate, light]).astype(np.float32))
    effects = Effects(color=cond.color, shadow=drawn["shadow"] if cond.shadow and cast is None else None, cast=cast,
                      shifts=shifts, gains=gains, hand=hand)
    return _frames((width, height), pose, model, wall, effects, drawn, rng), outlines, drawn


def _appearance(p: ClipParams, model: ObjectModel, kind: str, cam: Camera, cond: Conditions,
                cond_rng: Callable[[int], np.random.Generator], drawn: dict, wall: Wall,
                pose: Pose) -> tuple[Wall, ObjectModel, dict | None]:
    """The wall's texture and level, the object's pattern and tone, and a shadow cast by geometry, each from its
    own generator; records what it drew in ``drawn``. Returns the wall, the object and the cast shadow (or None).
    """
    plate, light = wall.plate, wall.light
    if cond.wall_texture > 0:
        factor, drawn["wall"] = appearance.wall_texture_map(*plate.shape[:2], cond.wall_texture, cond_rng(RNG_WALL),
                                                         colour=cond.color)
        plate = plate * factor
    paint = float(np.median(appearance.luma(plate / light[..., None])))  # the wall's typical paint, before light
    if cond.wall_level is not None:
        plate = plate * np.float32(cond.wall_level / paint)
        paint = cond.wall_level
    if cond.wall_level is not None or cond.wall_texture > 0:
        drawn["wall"] = {"level": round(paint, 4), **drawn.get("wall", {})}
    if cond.texture != "none" or cond.tone is not None:
        tex, drawn["object"] = appearance.dress_object(
            model.texture, model.outline, model.unit_from_tex, kind=kind, texture=cond.texture,
            contrast=cond.texture_contrast, tone=cond.tone, wall_luma=paint,
            px_per_unit=cam.focal * p.size_m / 2.0 / p.distance_m, rng=cond_rng(RNG_OBJECT))
        model = replace(model, texture=tex)
    cast = _cast_shadow(model, cam, cond, cond_rng(RNG_LIGHT), drawn, pose) if cond.cast else None
    return replace(wall, plate=plate), model, cast


def _cast_shadow(model: ObjectModel, cam: Camera, cond: Conditions, rng: np.random.Generator, drawn: dict,
                 pose: Pose) -> dict:
    """The shadow of :func:`appearance.shadow_geometry`: its exposure polygons (n, s, k, 2) and per-frame disc
    kernels for drawing, and its record (``drawn["shadow"]``): each frame's offset of the shadow's centroid from
    the object's, its penumbra and gap, with their medians as ``offset_px`` and ``softness_px`` (the disc's std)."""
    hs, hs_mid = pose.hs, pose.hs_mid
    to_cam = np.linalg.inv(cam.intrinsics)
    pts = np.c_[model.outline, np.ones(len(model.outline))]
    g = appearance.shadow_geometry(np.einsum("nsij,kj->nski", to_cam @ hs, pts),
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
            "kernels": [appearance.disc_kernel(d) for d in g["penumbra_px"]]}


def _darken(img: np.ndarray, spoly: np.ndarray, pad: int, darkness: float,
            blur: Callable[[np.ndarray], np.ndarray] | None) -> None:
    """Multiply the wall under a shadow's (s, k, 2) exposure polygons by 1 - darkness x its blurred coverage."""
    height, width = img.shape[:2]
    x0, y0, x1, y1 = crop_box(spoly, pad)
    region = paste_region(x0, y0, x1, y1, width, height)
    if region:
        cov = coverage(spoly, x0, y0, x1 - x0, y1 - y0)
        if blur is not None:
            cov = blur(cov)
        iy, ix, cy, cx = region
        img[iy, ix] *= (1.0 - darkness * cov[cy, cx])[..., None]


def _frames(size: tuple[int, int], pose: Pose, model: ObjectModel, wall: Wall, fx: Effects, drawn: dict,
            rng: np.random.Generator) -> Iterator[np.ndarray]:
    """The frames of :func:`draw_clip`, drawn one at a time, in order (the noise comes from ``rng`` in that order)."""
    width, height = size
    n = len(pose.polys)
    hand_frames = []
    for f in range(n):
        poly_f, shift = pose.polys[f], np.zeros(2)
        plate_f, light_f = wall.plate, wall.light
        if fx.shifts is not None:  # the whole scene moves by the shift: the plate is warped, polygons are moved
            shift = fx.shifts[f]
            a = np.array([[1.0, 0.0, shift[0] - wall.margin], [0.0, 1.0, shift[1] - wall.margin]])
            warped = cv2.warpAffine(wall.plate_light, a, (width, height), flags=cv2.INTER_CUBIC,
                                    borderMode=cv2.BORDER_REPLICATE)
            plate_f, light_f = warped[..., :3], warped[..., 3]
            poly_f = poly_f + shift
        img = plate_f.copy()
        if fx.shadow is not None:  # darkens the wall only, the same factor in every channel
            sh = fx.shadow
            sigma = sh["softness_px"]
            blur = (lambda c, s=sigma: cv2.GaussianBlur(c, (0, 0), s, borderType=cv2.BORDER_CONSTANT)) \
                if sigma > 0 else None
            _darken(img, poly_f + sh["offset_px"], int(np.ceil(4 * sigma)) + 2, sh["darkness"], blur)
        elif fx.cast is not None:  # the same, at the shadow's own place, its penumbra a disc
            k = fx.cast["kernels"][f]
            blur = None if k is None else (lambda c, k=k: cv2.filter2D(c, -1, k, borderType=cv2.BORDER_CONSTANT))
            _darken(img, fx.cast["polys"][f] + shift, 2 + (0 if k is None else k.shape[0] // 2), fx.cast["darkness"],
                    blur)
        lo = np.floor(poly_f.reshape(-1, 2).min(axis=0)).astype(int) - 2
        hi = np.ceil(poly_f.reshape(-1, 2).max(axis=0)).astype(int) + 2
        x0, y0 = max(lo[0], 0), max(lo[1], 0)
        x1, y1 = min(hi[0], width), min(hi[1], height)
        w, h = x1 - x0, y1 - y0
        alpha = coverage(poly_f, x0, y0, w, h)[..., None]
        # texture: OpenCV pixel centres are integers, ours are at +0.5
        to_crop = np.array([[1.0, 0, -x0 - 0.5 + shift[0]], [0, 1.0, -y0 - 0.5 + shift[1]], [0, 0, 1.0]])
        h_tex = to_crop @ pose.hs_mid[f] @ model.unit_from_tex
        colour = cv2.warpPerspective(model.texture, h_tex, (w, h), flags=cv2.INTER_LINEAR,
                                     borderMode=cv2.BORDER_REPLICATE)
        colour = colour * (pose.shade[f] * light_f[y0:y1, x0:x1, None])
        img[y0:y1, x0:x1] = img[y0:y1, x0:x1] * (1.0 - alpha) + colour * alpha
        if fx.hand is not None and fx.hand["tips"][f].max() > 0 and _draw_hand(img, fx.hand, f, shift, light_f):
            hand_frames.append(f)
        if fx.gains is not None:
            img *= float(fx.gains[f])
        frame = _sensor(img, fx.color, rng)
        del img
        if f == n - 1 and fx.hand is not None:  # before the last frame is handed over: the caller may stop there
            drawn["intruder"] = {k: v for k, v in fx.hand.items() if k != "tips"} | {"frames": hand_frames}
        yield frame


def _draw_hand(img: np.ndarray, hand: dict, f: int, shift: np.ndarray, light: np.ndarray) -> bool:
    """Draw the hand of :func:`hand_design` over frame ``f`` (lit by ``light``); whether any of it shows."""
    height, width = img.shape[:2]
    hpolys = np.stack([hand_polygon(hand["x_px"], hand["radius_px"], tip) for tip in hand["tips"][f]])
    hpolys = hpolys + shift
    x0, y0, x1, y1 = crop_box(hpolys, 2)
    region = paste_region(x0, y0, x1, y1, width, height)
    if not region:
        return False
    iy, ix, cy, cx = region
    ha = coverage(hpolys, x0, y0, x1 - x0, y1 - y0)[cy, cx][..., None]
    hc = np.array(hand["rgb"], np.float32) * light[iy, ix, None]
    img[iy, ix] = img[iy, ix] * (1.0 - ha) + hc * ha
    return bool(ha.max() > 0)


def _sensor(img: np.ndarray, color: bool, rng: np.random.Generator) -> np.ndarray:
    """The camera's frame of the light ``img`` (h, w, 3) float32 (changed in place): read and shot noise, 8 bits;
    a monochrome sensor records Rec.601 luminance, with one plane of noise. (h, w, 3) uint8 RGB."""
    if color:
        sigma = np.sqrt(0.8 + 0.012 * img)  # read noise plus shot noise, in DN
        img += rng.standard_normal(img.shape, dtype=np.float32) * sigma
        return np.clip(img + 0.5, 0, 255).astype(np.uint8)
    y = img[..., 0] * np.float32(REC601[0]) + img[..., 1] * np.float32(REC601[1]) \
        + img[..., 2] * np.float32(REC601[2])
    y += rng.standard_normal(y.shape, dtype=np.float32) * np.sqrt(0.8 + 0.012 * y)
    return np.repeat(np.clip(y + 0.5, 0, 255).astype(np.uint8)[..., None], 3, axis=2)
