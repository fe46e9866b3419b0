"""The geometry of the Cycles test clips (make_cycles_footage.py): the leaf card and its textures, its motion,
the camera's projection, the lamp, and the regions of a frame that the leaf changes. Plain numpy; no Blender.

Blender's world is Z up; the camera sits at the origin looking along +Y (image x is +X, image up is +Z), a
pinhole of ``FOCAL`` px at ``WIDTH`` px with the principal point at the picture's centre.
"""

from __future__ import annotations

import cv2
import numpy as np

from leafusd import physics, synth
from leafusd.errors import InputError
from leafusd.sprites import derive_back

WIDTH, HEIGHT, FPS, FRAMES = 480, 360, 120.0, 60
FOCAL = synth.FOCAL_PX_480  # synth's camera, so truth.json's pixel_size is synth's for a leaf
DISTANCE = synth.KINDS["leaf"].distance_m  # camera to the leaf's mean path, metres
SHUTTER = 0.5  # of the frame interval
MASK_SCALE = 4  # mask texels per sprite texel
REGION_MARGIN = 4.0  # px: the pixel filter's reach (Blackman-Harris, 1.5 px wide) and then some
PAD = 2  # px Blender renders beyond a region, so that its rounding of the border cannot cut into it
MIN_SIDE = 8  # px: the narrowest region asked of Blender
EXPOSURE_SAMPLES = 9  # instants of an exposure at which the leaf must be inside the picture
T_END = 170.0  # model time the falls are integrated to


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


def rotations(q: np.ndarray) -> np.ndarray:
    """(n, 4) unit quaternions (w, x, y, z) -> (n, 3, 3) rotations."""
    w, x, y, z = np.asarray(q, dtype=np.float64).T
    return np.stack([np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
                     np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
                     np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1)], axis=1)


