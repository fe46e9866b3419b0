"""Test footage from a renderer we did not write: a few short clips rendered by Blender's Cycles, with exact truth.

Each clip is a real leaf scan (``leafusd/data/sprites``, CC0) on a thin alpha-cut card, falling and swinging
along a path of the Andersen-Pesavento-Wang model (:mod:`leafusd.physics`) while it turns about its own axes
(the chord tilts with the model's angle, the leaf rolls about its chord and the fall plane precesses: some
frames are nearly edge-on), 6-20 cm in front of a procedural painted wall, lit by one disk lamp off the camera
axis and an ambient term. Cycles renders it with motion blur (shutter 0.5 of a frame) at 16 samples; sensor noise
is added (seeded) and the frames are encoded with H.264 (crf 21, grain tuning, yuv420p).

The ambient term is in the wall's and the leaf's shaders, seen by camera rays only, instead of a world background:
a world would be occluded by the leaf all around it (a faint contact shadow), and then the leaf would change every
pixel a little. As it is, the leaf changes the picture only on its card and in its shadow, so a frame is rendered
in those regions only, over a plate of the wall rendered once (:func:`regions`, :func:`compose`, which checks the
regions' edges against the plate): a tenth of the cost of whole frames.

The truth is the exact outline: the card's alpha mask is rasterised from the leaf's outline polygon
(:func:`leafusd.synth.leaf_model`), so projecting that polygon through the pose and the camera at each frame's
mid-exposure time gives the leaf's silhouette. A separate Cycles pass renders the leaf alone (no blur, 4x) at
some frames to check that projection against Blender's own. Like ``leafusd synth``, a clip keeps the leaf
``MARGIN_PX`` inside the picture at every instant of every exposure, and its face never turns below
``MIN_FACING`` of face-on (a clip that would break either is refused, not cut). Its shadow may leave the picture.

Runs in the project's venv; Blender runs in its own (``tests/interop/setup_blender.sh``):

    python tests/interop/make_cycles_footage.py [--out tests/data/cycles] [--blender .venv-blender/bin/python]

It does nothing when ``OUT/source.sha256`` already holds :func:`source_hash`. Blender's output is kept in a
cache, clip by clip, keyed by the Blender script's code, the clip's scene and its textures (``--cache``, default
``~/.cache/leafusd/cycles``), so a change to the noise or the encoding, or to one clip, renders nothing or that
clip again.
"""

from __future__ import annotations

import argparse
import ast
import hashlib
import json
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np

from leafusd import __version__, physics, synth
from leafusd.errors import InputError
from leafusd.exchange import jsonio
from leafusd.features import polygon_features
from leafusd.sprites import derive_back

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent.parent
BLENDER_SCRIPT = HERE / "cycles_footage.py"
WIDTH, HEIGHT, FPS, FRAMES = 480, 360, 120.0, 60
FOCAL = synth.FOCAL_PX_480  # synth's camera, so truth.json's pixel_size is synth's for a leaf
DISTANCE = synth.KINDS["leaf"].distance_m  # camera to the leaf's mean path, metres
SHUTTER, SAMPLES, SEED = 0.5, 16, 20261218
MASK_SCALE = 4  # mask texels per sprite texel
REGION_MARGIN = 4.0  # px: the pixel filter's reach (Blackman-Harris, 1.5 px wide) and then some
PAD = 2  # px Blender renders beyond a region, so that its rounding of the border cannot cut into it
MIN_SIDE = 8  # px: the narrowest region asked of Blender
#: A region's edge may differ from the plate by this much (16-bit): a quarter of an 8-bit step. Embree's hits on
#: the wall move by float rounding when the leaf is in the scene; a cut shadow differs by hundreds.
SEAM = 64
# the silhouette pass: its resolution factor, every how many frames, samples a pixel
SIL_SCALE, SIL_EVERY, SIL_SAMPLES = 4, 6, 16
KEYS_PER_FRAME = 8
EXPOSURE_SAMPLES = 9  # instants of an exposure at which the leaf must be inside the picture
#: Sensor noise in display units (0-1): read noise and a shot-noise term, sigma² = READ² + SHOT² · value (about
#: 4 levels of 255 on the mid-grey wall: a phone's sensor at 120 fps, high gain).
READ, SHOT = 2.0 / 255, 5.0 / 255
#: x264 at crf 21 with its grain tuning: without it, or with half the noise, the encoder keeps none of the noise
#: on the still wall (its blocks are skipped), which is not what a phone's bitrate does.
X264 = ["-crf", "21", "-tune", "grain", "-preset", "medium", "-threads", "1"]
T_END = 170.0  # model time the falls are integrated to

#: The clips: leaf, fall (APW inertia, release angle, start time, descent m/s), view (fall-plane yaw and its
#: precession, outline orientation, placement jitter), roll about the chord (mean, amplitude, Hz, phase),
#: wall (style, linear RGB, gap behind the leaf's path) and light (angle off the camera axis, its direction in
#: the picture counter-clockwise from +x, distance m, disk diameter m, direct radiance on the wall for albedo 1)
#: and ambient (linear RGB radiance for albedo 1).
CLIPS = [
    {"sprite": 0, "size_m": 0.085, "inertia": 0.9, "theta0": 0.4, "t_start": 70.0, "descent": 0.42,
     "yaw_deg": 2.0, "precession_deg_s": 6.0, "phi_deg": 15.0, "jitter": (-0.3, 0.2),
     "roll": (-10.0, 62.0, 1.3, 0.3), "wall": ("plaster", (0.62, 0.58, 0.50), 0.06),
     "light": (30.0, 135.0, 1.3, 0.30, 0.30), "ambient": (0.21, 0.22, 0.24)},
    {"sprite": 3, "size_m": 0.08, "inertia": 1.0, "theta0": -0.5, "t_start": 82.0, "descent": 0.45,
     "yaw_deg": -8.0, "precession_deg_s": -12.0, "phi_deg": 200.0, "jitter": (0.2, -0.2),
     "roll": (15.0, 72.0, 1.1, -0.6), "wall": ("brick", (0.55, 0.55, 0.57), 0.10),
     "light": (45.0, 60.0, 1.2, 0.15, 0.32), "ambient": (0.22, 0.22, 0.23)},
    {"sprite": 5, "size_m": 0.09, "inertia": 0.95, "theta0": 0.7, "t_start": 65.0, "descent": 0.40,
     "yaw_deg": 6.0, "precession_deg_s": 10.0, "phi_deg": 95.0, "jitter": (0.0, 0.3),
     "roll": (5.0, 76.0, 1.6, 4.0), "wall": ("stucco", (0.50, 0.56, 0.60), 0.15),
     "light": (35.0, 170.0, 1.4, 0.20, 0.30), "ambient": (0.18, 0.19, 0.21)},
    {"sprite": 6, "size_m": 0.08, "inertia": 1.05, "theta0": -0.2, "t_start": 90.0, "descent": 0.44,
     "yaw_deg": -5.0, "precession_deg_s": 25.0, "phi_deg": 300.0, "jitter": (-0.1, -0.3),
     "roll": (-20.0, 66.0, 1.0, 5.5), "wall": ("plaster", (0.66, 0.63, 0.60), 0.20),
     "light": (40.0, 100.0, 1.3, 0.15, 0.34), "ambient": (0.22, 0.21, 0.20)},
]


def source_hash(root: Path = ROOT) -> str:
    """sha256 of everything the committed clips come from: both scripts (their parameters live in them) and the
    sprites they use."""
    h = hashlib.sha256()
    sprites = sorted({c["sprite"] for c in CLIPS})
    for p in [BLENDER_SCRIPT, Path(__file__).resolve()] + [synth.SPRITE_DIR / f"leaf_{i:02d}.png" for i in sprites]:
        h.update(p.relative_to(root).as_posix().encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------- the leaf
def textures(sprite: int, half: float) -> tuple[dict[str, bytes], list[float], np.ndarray, np.ndarray]:
    """The plane's front, back and mask PNGs, their extent [x0, x1, y0, y1] (m), the outline on the plane
    ((k, 2) m) and the card, a convex polygon around the outline ((c, 2) m; rays through a card's cut-out draw
    fresh random numbers behind it, so a card as tight as this keeps the region that changes small).

    The mask is the outline's exact area coverage at ``MASK_SCALE`` times the sprite's resolution, so the plane's
    half-coverage cut is the outline itself.
    """
    model = synth.leaf_model(sprite)
    rgba = cv2.imread(str(synth.SPRITE_DIR / f"leaf_{sprite:02d}.png"), cv2.IMREAD_UNCHANGED)
    h, w = rgba.shape[:2]
    s, tx, ty = model.unit_from_tex[0, 0], model.unit_from_tex[0, 2], model.unit_from_tex[1, 2]
    # the texture's corners (OpenCV pixel-centre coordinates -0.5 and w - 0.5) on the plane
    extent = [half * (s * -0.5 + tx), half * (s * (w - 0.5) + tx),
              half * (-s * (h - 0.5) + ty), half * (-s * -0.5 + ty)]
    tex_from_unit = np.linalg.inv(model.unit_from_tex)
    poly = synth.apply_h(tex_from_unit, model.outline)  # OpenCV texture coordinates
    mask = synth.polygon_coverage((poly + 0.5) * MASK_SCALE, w * MASK_SCALE, h * MASK_SCALE)
    front = np.dstack([cv2.cvtColor(np.clip(model.texture + 0.5, 0, 255).astype(np.uint8), cv2.COLOR_RGB2BGR),
                       rgba[..., 3]])
    back = derive_back(front[..., [2, 1, 0, 3]])[:, ::-1][..., [2, 1, 0]]  # same texel, the paler lower side
    png = {"front": cv2.imencode(".png", front[..., :3])[1].tobytes(),
           "back": cv2.imencode(".png", np.ascontiguousarray(back))[1].tobytes(),
           "mask": cv2.imencode(".png", np.clip(mask * 65535.0 + 0.5, 0, 65535).astype(np.uint16))[1].tobytes()}
    hull = cv2.convexHull(model.outline.astype(np.float32))[:, 0, :].astype(np.float64)
    centre = hull.mean(axis=0)
    texel = 2.0 * s  # two sprite texels (unit coordinates) of room around the outline
    card = centre + (hull - centre) * (1.0 + texel / np.linalg.norm(hull - centre, axis=1, keepdims=True))
    return png, [float(v) for v in extent], model.outline * half, card * half


# ---------------------------------------------------------------------------------------------- the motion
def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def poses(c: dict, fall: physics.Fall, rate: float, origin: np.ndarray, t: np.ndarray
          ) -> tuple[np.ndarray, np.ndarray]:
    """Centres (n, 3) and rotations (n, 3, 3) (columns: the plane's x, y and normal in Blender's world, Z up)
    at times ``t`` (s)."""
    half = c["size_m"] / 2.0
    pose, start = fall.at(c["t_start"] + rate * t), fall.at(np.array([c["t_start"]]))
    psi = np.radians(c["yaw_deg"] + c["precession_deg_s"] * t)[:, None]
    zero = np.zeros_like(psi)
    horiz = np.concatenate([np.cos(psi), np.sin(psi), zero], axis=1)  # in the fall plane
    span = np.concatenate([-np.sin(psi), np.cos(psi), zero], axis=1)  # across it, away from the camera
    up = np.array([0.0, 0.0, 1.0])
    th = pose["theta"][:, None]
    chord, normal = np.cos(th) * horiz + np.sin(th) * up, -np.sin(th) * horiz + np.cos(th) * up
    mean, amp, hz, phase = c["roll"]
    rho = np.radians(-90.0 + mean + amp * np.sin(2 * np.pi * hz * t + phase))[:, None]
    face = np.cos(rho) * normal + np.sin(rho) * span  # roll about the chord; -90 deg faces the camera
    across = np.cross(face, chord)
    phi = np.radians(c["phi_deg"])
    ex, ey = np.cos(phi) * chord + np.sin(phi) * across, -np.sin(phi) * chord + np.cos(phi) * across
    centre = origin + half * ((pose["x"] - start["x"])[:, None] * horiz + (pose["y"] - start["y"])[:, None] * up)
    return centre, np.stack([ex, ey, face], axis=2)


def project(centre: np.ndarray, rot: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """The plane's outline ((k, 2) m) at poses ((n, 3), (n, 3, 3)) -> (n, k, 2) image px (x right, y down)."""
    pts = centre[:, None, :] + np.einsum("nij,kj->nki", rot[:, :, :2], outline)
    return np.stack([WIDTH / 2 + FOCAL * pts[..., 0] / pts[..., 1], HEIGHT / 2 - FOCAL * pts[..., 2] / pts[..., 1]],
                    axis=-1)


def quaternions(rot: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations -> (n, 4) unit quaternions (w, x, y, z), each on the side of the one before."""
    q = np.empty((len(rot), 4))
    for i, m in enumerate(rot):
        k = int(np.argmax([np.trace(m), m[0, 0], m[1, 1], m[2, 2]]))
        if k == 0:
            w = np.sqrt(1.0 + np.trace(m)) / 2
            v = [w, (m[2, 1] - m[1, 2]) / (4 * w), (m[0, 2] - m[2, 0]) / (4 * w), (m[1, 0] - m[0, 1]) / (4 * w)]
        else:  # Shepperd's method: divide by the largest component
            a, b, d = k - 1, k % 3, (k + 1) % 3
            r = np.sqrt(1.0 + m[a, a] - m[b, b] - m[d, d]) * 2
            v = np.empty(4)
            v[0], v[1 + a] = (m[d, b] - m[b, d]) / r, r / 4
            v[1 + b], v[1 + d] = (m[b, a] + m[a, b]) / r, (m[d, a] + m[a, d]) / r
        q[i] = v
        if i and q[i] @ q[i - 1] < 0:
            q[i] = -q[i]
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def design(c: dict, name: str, outline: np.ndarray) -> dict:
    """Place clip ``c``'s fall in the picture (as synth does) and check it; returns its motion.

    Raises
    ------
    InputError
        The leaf leaves the picture's margin, turns edge-on, travels too little or comes too near the wall.
    """
    fall = physics.simulate(inertia=c["inertia"], t_end=T_END, theta0=c["theta0"])
    tt = np.linspace(60.0, T_END, 2000)
    y = fall.at(tt)["y"]
    rate = c["descent"] / (-(y[-1] - y[0]) / (tt[-1] - tt[0]) * c["size_m"] / 2.0)
    if c["t_start"] + rate * FRAMES / FPS > T_END:
        raise InputError(f"{name}: the fall is integrated to model time {T_END}, the clip needs more")
    offsets = (np.linspace(0.0, 1.0, EXPOSURE_SAMPLES) - 0.5) * SHUTTER / FPS
    times = (np.arange(FRAMES)[:, None] / FPS + offsets[None]).ravel()
    frame = np.array([WIDTH, HEIGHT], dtype=np.float64)
    origin = np.array([0.0, DISTANCE, 0.0])
    for centring in range(3):  # perspective makes one shift approximate; the next ones settle it
        centre, rot = poses(c, fall, rate, origin, times)
        polys = project(centre, rot, outline)
        lo, hi = polys.reshape(-1, 2).min(axis=0), polys.reshape(-1, 2).max(axis=0)
        shift = frame / 2 - (lo + hi) / 2
        if centring == 0:
            shift += np.array(c["jitter"]) * np.maximum(frame - (hi - lo) - 2 * synth.MARGIN_PX, 0.0)
        if centring < 2:  # and the mean depth of the path at the camera's DISTANCE (truth's pixel_size)
            origin = origin + np.array([shift[0] * DISTANCE / FOCAL, DISTANCE - centre[:, 1].mean(),
                                        -shift[1] * DISTANCE / FOCAL])
    facing = np.abs(np.sum(rot[:, :, 2] * _unit(centre), axis=1))
    size = np.max(polys.max(axis=1) - polys.min(axis=1))
    mids = polys.reshape(FRAMES, EXPOSURE_SAMPLES, -1, 2)[:, EXPOSURE_SAMPLES // 2]
    travel = np.sum(np.linalg.norm(np.diff(mids.mean(axis=1), axis=0), axis=1))
    depth = centre[:, None, 1] + rot[:, None, 1, 0] * outline[None, :, 0] + rot[:, None, 1, 1] * outline[None, :, 1]
    wall_y = DISTANCE + c["wall"][2]
    problems = []
    if (lo < synth.MARGIN_PX).any() or (hi > frame - synth.MARGIN_PX).any():
        problems.append(f"the leaf spans {lo.round(1)}-{hi.round(1)} px, outside the margin")
    if facing.min() < synth.MIN_FACING:
        problems.append(f"it turns edge-on (facing {facing.min():.3f} < {synth.MIN_FACING})")
    if travel < synth.MIN_TRAVEL * size:
        problems.append(f"it travels {travel:.0f} px, less than {synth.MIN_TRAVEL} x its size {size:.0f} px")
    if depth.max() > wall_y - 0.015:
        problems.append(f"it comes within {100 * (wall_y - depth.max()):.1f} cm of the wall")
    if problems:
        raise InputError(f"{name}: " + "; ".join(problems))
    return {"fall": fall, "rate": rate, "origin": origin, "facing": facing.reshape(FRAMES, -1).min(axis=1),
            "size_px": float(size), "travel_px": float(travel), "nearest_wall_m": float(wall_y - depth.max())}


# ---------------------------------------------------------------------------------------------- the scene
def light_spec(c: dict, centre: np.ndarray) -> dict:
    """Where the lamp sits: ``angle`` off the axis from the leaf's mean position to the camera, towards the
    picture direction ``direction`` (counter-clockwise from +x), aimed at that position; its power gives the
    wall there a direct radiance of ``direct`` times its albedo (a small disk's irradiance is P cos / (pi r^2))."""
    angle, direction, distance, size, direct = c["light"]
    a, b = np.radians(angle), np.radians(direction)
    target = centre.mean(axis=0)
    toward = _unit(-target)
    side = np.array([np.cos(b), 0.0, np.sin(b)])
    side = _unit(side - (side @ toward) * toward)
    loc = target + distance * (np.cos(a) * toward + np.sin(a) * side)
    on_wall = target + np.array([0.0, c["wall"][2], 0.0])
    r = np.linalg.norm(on_wall - loc)
    cos_in = (on_wall[1] - loc[1]) / r
    power = direct * np.pi**2 * r * r / cos_in
    return {"location": loc.tolist(), "target": target.tolist(), "size_m": size, "power_w": float(power)}


def _rect(pts: np.ndarray, margin: float) -> list[int] | None:
    """The pixel rectangle [x0, y0, x1, y1) that holds (n, 2) points with ``margin`` px to spare, cut to the frame
    and at least ``MIN_SIDE`` px a side (Blender renders no thinner border); None when it lies outside."""
    lo, hi = np.floor(pts.min(axis=0) - margin), np.ceil(pts.max(axis=0) + margin)
    size = np.array([WIDTH, HEIGHT])
    if (hi <= 0).any() or (lo >= size).any():
        return None
    lo, hi = np.clip(lo, 0, size), np.clip(hi, 0, size)
    lo = np.minimum(lo, size - MIN_SIDE)
    hi = np.maximum(hi, lo + MIN_SIDE)
    return [int(lo[0]), int(lo[1]), int(hi[0]), int(hi[1])]


def regions(c: dict, m: dict, card: np.ndarray, lamp: dict) -> list[list[list[int]]]:
    """Per frame, the rectangles where the leaf changes the picture: its card over the exposure (a ray through
    the card's cut-out draws other random numbers behind it, so the whole card counts) and its shadow (the card
    cast from points around the lamp's disk onto the wall), with ``REGION_MARGIN`` px for the pixel filter and
    the motion between the exposure's instants."""
    offsets = (np.linspace(0.0, 1.0, EXPOSURE_SAMPLES) - 0.5) * SHUTTER / FPS
    times = (np.arange(FRAMES)[:, None] / FPS + offsets[None]).ravel()
    centre, rot = poses(c, m["fall"], m["rate"], m["origin"], times)
    pts = centre[:, None, :] + np.einsum("nij,kj->nki", rot[:, :, :2], card)  # (n, c, 3) world
    loc, aim = np.array(lamp["location"]), _unit(np.array(lamp["target"]) - np.array(lamp["location"]))
    u = _unit(np.cross(aim, [0.0, 0.0, 1.0]))
    v = np.cross(u, aim)
    ang = np.linspace(0, 2 * np.pi, 16, endpoint=False)
    rim = loc + lamp["size_m"] / 2 * (np.cos(ang)[:, None] * u + np.sin(ang)[:, None] * v)  # (16, 3)
    wall_y = DISTANCE + c["wall"][2]
    t = (wall_y - rim[None, None, :, 1]) / (pts[:, :, None, 1] - rim[None, None, :, 1])
    shadow = rim[None, None] + t[..., None] * (pts[:, :, None, :] - rim[None, None])  # (n, k, 16, 3)

    def image(p: np.ndarray) -> np.ndarray:
        return np.stack([WIDTH / 2 + FOCAL * p[..., 0] / p[..., 1], HEIGHT / 2 - FOCAL * p[..., 2] / p[..., 1]], -1)

    own = image(pts).reshape(FRAMES, -1, 2)
    cast = image(shadow).reshape(FRAMES, -1, 2)
    out = [[_rect(own[f], REGION_MARGIN), _rect(cast[f], REGION_MARGIN)] for f in range(FRAMES)]
    return [[r for r in f if r is not None] for f in out]  # a shadow may leave the picture


def _padded(rect: list[int]) -> list[int]:
    x0, y0, x1, y1 = rect
    return [max(x0 - PAD, 0), max(y0 - PAD, 0), min(x1 + PAD, WIDTH), min(y1 + PAD, HEIGHT)]


def clip_scene(i: int, c: dict) -> tuple[dict, dict, dict[str, bytes]]:
    """Clip ``i``: its Blender scene entry (texture paths still to fill), its capture record and its textures."""
    name = f"clip_{i:03d}"
    png, extent, outline, card = textures(c["sprite"], c["size_m"] / 2.0)
    m = design(c, name, card)
    keys_t = (np.arange(-KEYS_PER_FRAME // 2, FRAMES * KEYS_PER_FRAME + KEYS_PER_FRAME // 2)) / KEYS_PER_FRAME
    kc, kr = poses(c, m["fall"], m["rate"], m["origin"], keys_t / FPS)
    fc, fr = poses(c, m["fall"], m["rate"], m["origin"], np.arange(FRAMES) / FPS)
    keys = np.c_[keys_t, kc, quaternions(kr)]
    style, rgb, gap = c["wall"]
    lamp = light_spec(c, fc)
    rects = regions(c, m, card, lamp)
    sil_frames = list(range(0, FRAMES, SIL_EVERY))
    mids = project(fc, fr, outline)
    sil_rects = [_rect(mids[f], 2.0) for f in sil_frames]
    scene = {"name": name, "frames": FRAMES, "seed": SEED + i, "samples": SAMPLES, "shutter": SHUTTER,
             "plane_m": extent, "card_m": card.tolist(), "keys": np.round(keys, 9).tolist(),
             "wall": {"style": style, "rgb": list(rgb), "y_m": DISTANCE + gap},
             "light": lamp, "ambient": list(c["ambient"]), "regions": [[_padded(r) for r in f] for f in rects],
             "silhouette": {"frames": sil_frames, "scale": SIL_SCALE, "samples": SIL_SAMPLES,
                            "regions": sil_rects}}
    record = {"name": name, "frames": FRAMES, "inertia": c["inertia"], "theta0_rad": c["theta0"],
              "t_start": c["t_start"], "rate": m["rate"], "yaw_deg": c["yaw_deg"],
              "precession_deg_s": c["precession_deg_s"], "elevation_deg": 0.0, "phi_deg": c["phi_deg"],
              "size_m": c["size_m"], "distance_m": DISTANCE, "shape": f"leaf_{c['sprite']:02d}.png",
              "offset_m": [float(m["origin"][0]), float(m["origin"][2])],
              "cycles": {"roll_deg_hz_phase": list(c["roll"]), "wall": {"style": style, "rgb": list(rgb), "gap_m": gap},
                         "light": lamp, "ambient": list(c["ambient"]), "samples": SAMPLES, "seed": SEED + i,
                         "min_facing": round(float(m["facing"].min()), 4),
                         "nearest_wall_m": round(m["nearest_wall_m"], 4), "size_px": round(m["size_px"], 2),
                         "travel_px": round(m["travel_px"], 2), "regions": rects,
                         "poses": {"centre_m": np.round(fc, 9).tolist(),
                                   "quaternion_wxyz": np.round(quaternions(fr), 9).tolist()}}}
    return scene, record, png


def rotations(q: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions (w, x, y, z) -> (n, 3, 3) rotations."""
    w, x, y, z = np.asarray(q, dtype=np.float64).T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], axis=1)


def recorded_outlines(record: dict) -> np.ndarray:
    """A capture.json clip's truth outlines ((n, k, 2) px) from its recorded poses and leaf: what truth.json
    holds, computed again without Blender."""
    sprite = int(record["shape"].removeprefix("leaf_").removesuffix(".png"))
    outline = synth.leaf_model(sprite).outline * record["size_m"] / 2.0
    p = record["cycles"]["poses"]
    return project(np.array(p["centre_m"]), rotations(np.array(p["quaternion_wxyz"])), outline)


def truth_sequence(record: dict) -> dict:
    """The clip's truth, a features ``sequences[]`` entry, made as ``leafusd synth`` makes its own."""
    return synth.truth_sequence(record["name"], record["name"] + ".mp4", recorded_outlines(record), (WIDTH, HEIGHT))


# ---------------------------------------------------------------------------------------------- rendering
def _code(path: Path) -> bytes:
    """A script's code without its docstrings and comments (what a render depends on), as its AST."""
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        body = getattr(node, "body", None)
        if isinstance(node, ast.Module | ast.FunctionDef | ast.ClassDef) and body and isinstance(body[0], ast.Expr) \
                and isinstance(body[0].value, ast.Constant) and isinstance(body[0].value.value, str):
            node.body = body[1:] or [ast.Pass()]
    return ast.dump(tree).encode()


def render(scenes: list[dict], pngs: list[dict[str, bytes]], cache: Path, blender: Path) -> list[Path]:
    """Each clip's Blender output folder (plate, regions, silhouettes), from the cache when it has it (keyed by the
    Blender script's code, the clip's scene and its textures), else rendered into it."""
    folders = []
    for scene, png in zip(scenes, pngs, strict=True):
        h = hashlib.sha256(_code(BLENDER_SCRIPT))
        h.update(json.dumps(scene, sort_keys=True).encode())
        for k in sorted(png):
            h.update(hashlib.sha256(png[k]).digest())
        folder = cache / h.hexdigest()[:20]
        folders.append(folder / scene["name"])
        if (folder / "done").is_file():
            print(f"make_cycles_footage: {scene['name']} from the cache {folder}", file=sys.stderr)
            continue
        (folder / "textures").mkdir(parents=True, exist_ok=True)
        paths = {}
        for k, data in png.items():
            paths[k] = str(folder / "textures" / f"{k}.png")
            Path(paths[k]).write_bytes(data)
        spec = {"width": WIDTH, "height": HEIGHT, "fps": FPS, "focal_px": FOCAL,
                "clips": [{**scene, "textures": paths}]}
        (folder / "scene.json").write_text(json.dumps(spec))
        t0 = time.perf_counter()
        r = subprocess.run([str(blender), str(BLENDER_SCRIPT), str(folder / "scene.json"), str(folder)],
                           capture_output=True, text=True)
        if r.returncode != 0:
            raise RuntimeError(f"Blender failed ({r.returncode}):\n{r.stdout[-3000:]}\n{r.stderr[-3000:]}")
        print(f"make_cycles_footage: {scene['name']} rendered in {time.perf_counter() - t0:.0f} s", file=sys.stderr)
        (folder / "done").write_text(r.stdout[-2000:])
    return folders


def sensor(frame: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """A 16-bit display-referred render ((h, w, 3) BGR) with sensor noise, as 8-bit RGB."""
    v = frame[..., ::-1].astype(np.float32) / 65535.0
    sigma = np.sqrt(READ * READ + SHOT * SHOT * v)
    noisy = v + sigma * rng.standard_normal(v.shape, dtype=np.float32)
    return np.clip(noisy * 255.0 + 0.5, 0, 255).astype(np.uint8)


def encode(path: Path, frames: Iterator[np.ndarray]) -> None:
    """(h, w, 3) uint8 RGB frames -> an H.264 (yuv420p) file, with imageio-ffmpeg's ffmpeg and ``X264``."""
    import imageio_ffmpeg

    tmp = path.with_name(f".{path.name}.tmp.mp4")
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-y", "-v", "error", "-f", "rawvideo", "-vcodec", "rawvideo",
           "-s", f"{WIDTH}x{HEIGHT}", "-pix_fmt", "rgb24", "-r", f"{FPS:g}", "-i", "-", "-an", "-vcodec", "libx264",
           "-pix_fmt", "yuv420p", *X264, str(tmp)]
    with subprocess.Popen(cmd, stdin=subprocess.PIPE, stderr=subprocess.PIPE) as p:
        for frame in frames:
            p.stdin.write(np.ascontiguousarray(frame).tobytes())
        p.stdin.close()
        err = p.stderr.read().decode(errors="replace")
    if p.returncode != 0:
        raise RuntimeError(f"{path}: ffmpeg failed: {err.strip()}")
    tmp.replace(path)


def compose(folder: Path, rects: list[list[int]], f: int) -> np.ndarray:
    """Frame ``f`` of a clip's Blender output: the plate, with each region where the leaf reaches replaced by that
    region's render ((h, w, 3) uint16 BGR).

    Raises
    ------
    RuntimeError
        A render differs from the plate along the edge of the regions' union: the leaf or its shadow reaches
        past it, and the frame would show a seam.
    """
    plate = cv2.imread(str(folder / "plate.png"), cv2.IMREAD_UNCHANGED)
    frame = plate.copy()
    inside = np.zeros(plate.shape[:2], bool)
    for x0, y0, x1, y1 in rects:
        inside[y0:y1, x0:x1] = True
    # the union's own pixels next to a pixel outside it (the frame's border is no seam)
    outside = np.pad(~inside, 1, constant_values=False)
    edge = inside & (outside[:-2, 1:-1] | outside[2:, 1:-1] | outside[1:-1, :-2] | outside[1:-1, 2:])
    for k, (x0, y0, x1, y1) in enumerate(rects):
        part = cv2.imread(str(folder / f"beauty_{f:04d}_{k}.png"), cv2.IMREAD_UNCHANGED)
        frame[y0:y1, x0:x1] = part[y0:y1, x0:x1]
        ring = np.zeros_like(edge)
        ring[y0:y1, x0:x1] = edge[y0:y1, x0:x1]
        diff = np.abs(part.astype(np.int32) - plate)[ring]
        if diff.size and diff.max() > SEAM:
            raise RuntimeError(f"{folder.name} frame {f}: region {k} {rects[k]} differs from the plate on the "
                               f"regions' edge by up to {diff.max()}/65535: the leaf reaches past it")
    return frame


def _mask_measures(a: np.ndarray, theta: float) -> dict[str, float]:
    """Centroid, area (px²) and extents along ``theta`` (half-coverage edge points) of a SIL_SCALE x coverage
    mask, in frame px."""
    from leafusd.features import axis_extents, edge_points

    ys, xs = np.mgrid[0:a.shape[0], 0:a.shape[1]]
    m00 = a.sum()
    l1, l2 = axis_extents(edge_points(a, 0.5) / SIL_SCALE, theta)
    return {"cx": (a * (xs + 0.5)).sum() / m00 / SIL_SCALE, "cy": (a * (ys + 0.5)).sum() / m00 / SIL_SCALE,
            "area": m00 / SIL_SCALE**2, "l1": l1, "l2": l2}


def silhouette_check(folder: Path, outlines: np.ndarray, frames: list[int]) -> dict:
    """Largest differences between Blender's own silhouette pass (the leaf alone, no blur, box-filtered at
    SIL_SCALE x) and the projected truth outline's exact coverage on the same grid, measured alike: centroid,
    area, extents along the truth's axis, and ``mismatch``, the coverage that differs, as a share of the area.
    (Against the polygon's own extents the mask's would be short at sharp lobe tips, where the half-coverage
    isoline retreats from the vertex by a good part of a pixel.)"""
    worst = {"cx": 0.0, "cy": 0.0, "l1": 0.0, "l2": 0.0, "area_ratio": 0.0, "mismatch": 0.0}
    for f in frames:
        a = cv2.imread(str(folder / f"sil_{f:04d}.png"), cv2.IMREAD_UNCHANGED)[..., 3].astype(np.float64) / 65535.0
        ys, xs = np.nonzero(a > 0)
        y0, y1, x0, x1 = max(ys.min() - 4, 0), ys.max() + 5, max(xs.min() - 4, 0), xs.max() + 5
        a = a[y0:y1, x0:x1]
        exact = synth.polygon_coverage(outlines[f] * SIL_SCALE - [x0, y0], x1 - x0, y1 - y0)
        theta = polygon_features(outlines[f])["theta"]
        got, want = _mask_measures(a, theta), _mask_measures(exact, theta)
        diffs = {k: got[k] - want[k] for k in ("cx", "cy", "l1", "l2")}
        diffs["area_ratio"] = got["area"] / want["area"] - 1.0
        diffs["mismatch"] = np.abs(a - exact).sum() / exact.sum()
        worst = {k: max(worst[k], abs(float(v))) for k, v in diffs.items()}
    return {"frames": frames, "scale": SIL_SCALE, **{k: round(v, 5) for k, v in worst.items()}}


# ---------------------------------------------------------------------------------------------- the footage
def write_footage(out: Path, folders: list[Path], records: list[dict], digest: str) -> None:
    """Noise, encode and write the clips, truth.json, capture.json and source.sha256 into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    sequences = []
    for i, rec in enumerate(records):
        rng = np.random.default_rng([SEED, i])
        rects = rec["cycles"]["regions"]
        frames = (sensor(compose(folders[i], rects[f], f), rng) for f in range(rec["frames"]))
        encode(out / f"{rec['name']}.mp4", frames)
        seq = truth_sequence(rec)
        rec["cycles"]["silhouette_check"] = silhouette_check(folders[i], recorded_outlines(rec),
                                                             list(range(0, rec["frames"], SIL_EVERY)))
        sequences.append(seq)
    cam = synth.Camera(FOCAL, WIDTH, HEIGHT, 0.0)
    generator = f"tests/interop/make_cycles_footage.py (Blender Cycles), leafusd {__version__}"
    truth = synth._truth_document(sequences, FPS, "leaf", cam, generator)
    jsonio.write(out / "truth.json", truth, "leafusd.features")
    capture = {"format": "leafusd.capture", "version": 1, "fps": FPS, "frame_size": [WIDTH, HEIGHT],
               "pixel_size": truth["pixel_size"], "kind": "leaf", "seed": SEED, "codec": "h264",
               "generator": generator, "exposure": SHUTTER, "clips": records}
    jsonio.write(out / "capture.json", capture, "leafusd.capture")
    (out / "source.sha256").write_text(digest + "\n")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=ROOT / "tests" / "data" / "cycles")
    ap.add_argument("--blender", type=Path, default=ROOT / ".venv-blender" / "bin" / "python")
    ap.add_argument("--cache", type=Path, default=Path.home() / ".cache" / "leafusd" / "cycles")
    ap.add_argument("--force", action="store_true", help="write the footage even when its hash is current")
    ap.add_argument("--preview", help="render only these frames (e.g. 0,30) of every clip into OUT/preview and "
                    "stop: a quick look, nothing cached or written")
    args = ap.parse_args(argv)
    digest = source_hash()
    stamp = args.out / "source.sha256"
    if not args.force and stamp.is_file() and stamp.read_text().split()[0] == digest:
        print(f"make_cycles_footage: {args.out} is up to date ({digest[:12]})", file=sys.stderr)
        return 0
    scenes, records, pngs = [], [], []
    for i, c in enumerate(CLIPS):
        scene, record, png = clip_scene(i, c)
        scenes.append(scene)
        records.append(record)
        pngs.append(png)
    if args.preview:
        frames = [int(f) for f in args.preview.split(",")]
        scenes = [{**s, "preview": frames} for s in scenes]
        folders = render(scenes, pngs, args.out / "preview", args.blender)
        for rec, folder in zip(records, folders, strict=True):
            for f in frames:
                img = compose(folder, rec["cycles"]["regions"][f], f)
                cv2.imwrite(str(args.out / "preview" / f"{rec['name']}_{f:04d}.png"),
                            sensor(img, np.random.default_rng(f))[..., ::-1])
        return 0
    folders = render(scenes, pngs, args.cache, args.blender)
    write_footage(args.out, folders, records, digest)
    print(f"make_cycles_footage: wrote {len(records)} clips into {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
