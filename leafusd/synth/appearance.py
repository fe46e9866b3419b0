"""Hard footage for :mod:`leafusd.synth`: textured and toned objects, textured walls, shadows cast by geometry.

Real leaves carry their own texture (veins, stripes, blotches), can be darker than their wall or lighter, walls
carry paint grain, stains and mortar lines, and a lamp far off the camera's axis throws the shadow of a leaf far
from the wall a few centimetres off it. Everything here works on plain arrays (no import of the rest of
:mod:`leafusd.synth`); every random step takes its own generator.

Conventions: textures are (h, w, 3) float32 RGB 0-255; ``inside`` is an (h, w) bool mask of the texels inside the
outline; plate coordinates are the object's unit coordinates (max radius 1).
"""

from __future__ import annotations

import colorsys
import math

import cv2
import numpy as np

from ..choices import TEXTURES
from ..errors import InputError, check_choice

REC601 = np.array((0.299, 0.587, 0.114), np.float32)
#: The texture contrast ``texture`` gets when none is given: the pattern's dark parts 60% below the rest.
TEXTURE_CONTRAST = 0.6
#: A cast shadow's geometry when only some of it is given: light 30 deg off the camera's axis, the leaf 10 cm
#: from the wall at its closest, a light of 2 deg (a bulb a few metres off).
LIGHT_ANGLE, WALL_DISTANCE, LIGHT_SIZE = 30.0, 0.10, 2.0
#: The fraction of the texels whose darkness ``texture_contrast`` sets for veins: the darkest 1%.
VEIN_QUANTILE = 0.01


def luma(rgb: np.ndarray) -> np.ndarray:
    """Rec.601 luminance of (..., 3) RGB."""
    return np.asarray(rgb, np.float32) @ REC601


def _r(x: float) -> float:
    return round(float(x), 4)


# ---------------------------------------------------------------------------------------------- the object
def texel_grid(unit_from_tex: np.ndarray, outline: np.ndarray, shape: tuple[int, int]) -> tuple:
    """Plate coordinates of every texel and the texels inside the outline.

    Returns
    -------
    uv : (h, w, 2) float32, plate coordinates of each texel centre
    inside : (h, w) bool
    """
    h, w = shape
    y, x = np.mgrid[0:h, 0:w].astype(np.float64)
    p = np.stack([x, y, np.ones_like(x)], axis=-1) @ unit_from_tex.T
    uv = (p[..., :2] / p[..., 2:3]).astype(np.float32)
    tex_from_unit = np.linalg.inv(unit_from_tex)
    q = np.c_[outline, np.ones(len(outline))] @ tex_from_unit.T
    q = q[:, :2] / q[:, 2:3]
    mask = np.zeros((h, w), np.uint8)
    cv2.fillPoly(mask, [np.round(q * 16).astype(np.int32)], 1, cv2.LINE_8, shift=4)
    return uv, mask > 0


def camera_prefilter(tex: np.ndarray, texels_per_px: float) -> np.ndarray:
    """What a camera pixel integrates: a Gaussian of a pixel box's std (r/sqrt(12) texels for r texels a pixel)."""
    if texels_per_px <= 1.0:
        return tex.copy()
    return cv2.GaussianBlur(tex, (0, 0), texels_per_px / math.sqrt(12.0), borderType=cv2.BORDER_REPLICATE)


def strengthen_veins(tex: np.ndarray, inside: np.ndarray, contrast: float, texels_per_px: float) -> tuple:
    """The scan's own structure (veins, spots), its high-pass log-luminance scaled up at the camera's scale.

    The local mean is a Gaussian of 3 camera pixels (veins are narrower, the leaf's colour field is wider); the
    gain on ``log(L / local)`` is the one that puts the darkest 1% of the texels inside at ``1 - contrast`` of
    their local mean, so the contrast is what the pixels show, whatever the scan.

    Returns the texture (h, w, 3) float32 and the gain.
    """
    pre = camera_prefilter(tex, texels_per_px)
    lum = np.maximum(luma(pre), 1.0)
    r = max(texels_per_px, 1.0)
    local = np.maximum(cv2.GaussianBlur(lum, (0, 0), 3.0 * r, borderType=cv2.BORDER_REPLICATE), 1.0)
    hp = np.log(lum / local)
    q = float(np.quantile(hp[inside], VEIN_QUANTILE))
    gain = math.log(1.0 - contrast) / q if q < 0 and contrast > 0 else 1.0
    return pre * np.exp((gain - 1.0) * hp)[..., None], gain


def _tint(hue_range: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """A colour of luminance 1 (a hue and saturation): the pattern changes the hue, its darkness stays set."""
    hue, sat = float(rng.uniform(*hue_range)), float(rng.uniform(0.15, 0.7))
    rgb = np.array(colorsys.hsv_to_rgb(hue % 1.0, sat, 1.0), np.float32)
    return rgb / float(luma(rgb))


def stripes_mask(uv: np.ndarray, px_per_unit: float, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """Wavy parallel stripes on the plate, with edges anti-aliased over one camera pixel. (h, w) float32 in [0, 1]."""
    angle = float(rng.uniform(0.0, np.pi))
    period, duty, phase = float(rng.uniform(0.18, 0.45)), float(rng.uniform(0.3, 0.55)), float(rng.uniform(0, 1))
    wobble, wave, wphase = float(rng.uniform(0.0, 0.08)), float(rng.uniform(0.5, 1.5)), float(rng.uniform(0, 6.3))
    c, s = math.cos(angle), math.sin(angle)
    across, along = uv[..., 0] * c + uv[..., 1] * s, -uv[..., 0] * s + uv[..., 1] * c
    t = (across + wobble * np.sin(2 * np.pi * along / wave + wphase)) / period + phase
    q = np.abs(t - np.floor(t) - 0.5)  # 0 in a stripe's middle
    m = np.clip((duty / 2 - q) * period * px_per_unit + 0.5, 0.0, 1.0).astype(np.float32)
    return m, {"angle_deg": _r(math.degrees(angle)), "period": _r(period), "duty": _r(duty)}


def blotches_mask(inside: np.ndarray, texels_per_unit: float, texels_per_px: float,
                  rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """Organic blotches: smoothed white noise above the quantile that gives the drawn area fraction, with edges
    anti-aliased over one camera pixel (the level's distance is its excess over its gradient). (h, w) float32."""
    scale, share = float(rng.uniform(0.06, 0.16)), float(rng.uniform(0.2, 0.45))
    field = cv2.GaussianBlur(rng.standard_normal(inside.shape).astype(np.float32), (0, 0), scale * texels_per_unit,
                             borderType=cv2.BORDER_REFLECT)
    field /= max(float(field[inside].std()), 1e-9)
    level = float(np.quantile(field[inside], 1.0 - share))
    gy, gx = np.gradient(field)
    dist = (field - level) / np.maximum(np.hypot(gx, gy), 1e-6)  # texels, signed
    m = np.clip(dist / max(texels_per_px, 1.0) + 0.5, 0.0, 1.0).astype(np.float32)
    return m, {"scale": _r(scale), "share": _r(share)}


def dress_object(
    tex: np.ndarray, outline: np.ndarray, unit_from_tex: np.ndarray, *, kind: str, texture: str, contrast: float,
    tone: float | None, wall_luma: float, px_per_unit: float, rng: np.random.Generator,
) -> tuple[np.ndarray, dict]:
    """The object's texture with its pattern and tone: what ``texture``, ``texture_contrast`` and ``tone`` ask.

    Parameters
    ----------
    tex : (h, w, 3) float32, the object's own colours (the leaf scan, the petal's or the card's gradient)
    outline : (k, 2) plate coordinates; unit_from_tex : (3, 3), texel px to plate coordinates
    texture : one of ``TEXTURES``: the pattern's dark parts are ``1 - contrast`` of the rest (veins: the darkest
        1% of texels, of their local mean); stripes and blotches are tinted a random hue of that darkness
    tone : the object's mean albedo luminance over the wall's, ``wall_luma``; None keeps its own colours
    px_per_unit : camera px per plate unit (the texture is prefiltered to the camera's scale when textured)

    Returns
    -------
    texture : (h, w, 3) float32 RGB; record : dict (capture.json's per-clip ``object``)
    """
    uv, inside = texel_grid(unit_from_tex, outline, tex.shape[:2])
    texels_per_unit = 1.0 / float(np.hypot(unit_from_tex[0, 0], unit_from_tex[1, 0]))
    texels_per_px = texels_per_unit / px_per_unit
    record: dict = {"texture": texture}
    out = tex
    if texture == "veins":
        out, gain = strengthen_veins(tex, inside, contrast, texels_per_px)
        record |= {"contrast": _r(contrast), "gain": _r(gain)}
    elif texture in ("stripes", "blotches"):
        pre = camera_prefilter(tex, texels_per_px)
        if texture == "stripes":
            m, params = stripes_mask(uv, px_per_unit, rng)
        else:
            m, params = blotches_mask(inside, texels_per_unit, texels_per_px, rng)
        hues = {"leaf": (-0.05, 0.35), "petal": (0.75, 1.02)}.get(kind, (0.0, 1.0))  # browns to greens, reds
        tint = _tint(hues, rng)
        # the pattern's colour is the texel's tinted, scaled to 1 - contrast of the texel's luminance exactly
        tinted = pre * tint * ((1.0 - contrast) * luma(pre) / np.maximum(luma(pre * tint), 1e-6))[..., None]
        out = pre * (1.0 - m[..., None]) + tinted * m[..., None]
        record |= {"contrast": _r(contrast), **params, "tint_rgb": [_r(v) for v in tint]}
    if tone is not None:
        out = out * (tone * wall_luma / float(luma(out)[inside].mean()))
        record["tone"] = _r(tone)
    lum = luma(out)[inside] / wall_luma
    record["albedo_to_wall"] = [_r(np.quantile(lum, 0.01)), _r(lum.mean()), _r(np.quantile(lum, 0.99))]
    return np.ascontiguousarray(out, dtype=np.float32), record


def check_texture(texture: str, kind: str) -> None:
    """Veins are the leaf scans' own: a petal or a card has none to strengthen."""
    check_choice("texture", texture, TEXTURES)
    if texture == "veins" and kind != "leaf":
        raise InputError(f"texture veins strengthens the leaf scans' own veins; a {kind} has none: use stripes or "
                         "blotches", parameter="texture")


# ---------------------------------------------------------------------------------------------- the wall
def _brick_lines(h: int, w: int, depth: float, rng: np.random.Generator) -> tuple[np.ndarray, dict]:
    """A brick or tile bond: courses of bricks (faces a little uneven), mortar lines darker or lighter by up to
    ``depth``, anti-aliased. (h, w) float32 factor around 1."""
    course = float(rng.uniform(0.07, 0.13)) * h
    length = course * float(rng.uniform(2.2, 3.4))
    joint = course * float(rng.uniform(0.04, 0.14))  # grout of tiles to the 1 cm mortar of 7.5 cm courses
    sign = -1.0 if rng.random() < 0.75 else 1.0  # mortar is mostly darker than the face
    strength = depth * float(rng.uniform(0.6, 1.0))
    ox, oy = float(rng.uniform(0, length)), float(rng.uniform(0, course))
    y, x = np.mgrid[0:h, 0:w].astype(np.float32)
    row = np.floor((y + oy) / course)
    xs = x + ox + 0.5 * length * (row % 2)
    col = np.floor(xs / length)
    dy = np.abs((y + oy) - (row + 0.5) * course)  # from the course's middle
    dx = np.abs(xs - (col + 0.5) * length)
    mortar = np.maximum(np.clip(dy - (course - joint) / 2 + 0.5, 0, 1), np.clip(dx - (length - joint) / 2 + 0.5, 0, 1))
    row, col = row.astype(np.int32), (col - col.min()).astype(np.int32)
    levels = 1.0 + 0.15 * depth * rng.standard_normal((int(row.max()) + 1, int(col.max()) + 1))
    faces = levels.astype(np.float32)[row, col]  # each brick's face a little lighter or darker
    out = faces * (1.0 - mortar) + (1.0 + sign * strength) * mortar
    return out.astype(np.float32), {"course_px": _r(course), "brick_px": _r(length), "joint_px": _r(joint),
                                    "mortar": "dark" if sign < 0 else "light"}


def wall_texture_map(
    h: int, w: int, depth: float, rng: np.random.Generator, *, colour: bool,
) -> tuple[np.ndarray, dict]:
    """A wall's texture as a factor on its paint: grain, mottling, stains and, on some walls, brick or tile lines.

    depth : the texture's strength (fraction, at most 0.5): grain of std depth/6, mottling of std depth/8, stains
        darker by up to ``depth``, mortar lines darker (or lighter) by 60-100% of it
    colour : a stain is brownish (darkens blue most, red least, at the same luminance); else grey

    Returns
    -------
    (h, w, 3) float32 around 1, and its record (capture.json's per-clip ``wall``)
    """
    grain = cv2.GaussianBlur(rng.standard_normal((h, w)).astype(np.float32), (0, 0), 0.8)
    grain /= max(float(grain.std()), 1e-9)
    coarse = rng.standard_normal((max(h // 40, 2) + 2, max(w // 40, 2) + 2)).astype(np.float32)
    mottle = cv2.resize(coarse, (w, h), interpolation=cv2.INTER_CUBIC)
    mottle /= max(float(mottle.std()), 1e-9)
    f = 1.0 + depth / 6 * grain + depth / 8 * mottle
    yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
    absorb = np.array([0.7, 0.9, 1.25], np.float32)  # a brownish stain: how much more it darkens each channel
    stains = np.zeros((h, w), np.float32)
    n_stains = int(rng.integers(1, 5))
    for _ in range(n_stains):
        cx, cy = float(rng.uniform(0, w)), float(rng.uniform(0, h))
        radius = float(rng.uniform(0.03, 0.12)) * min(h, w)
        amount = depth * float(rng.uniform(0.4, 1.0))
        blob = np.exp(-((xx - cx) ** 2 + (yy - cy) ** 2) / (2 * radius**2)) * (1 + 0.4 * mottle)
        stains = np.maximum(stains, np.clip(blob, 0, 1) * amount)
    brick = rng.random() < 0.4
    record: dict = {"texture": _r(depth), "stains": n_stains, "bricks": bool(brick)}
    if brick:
        lines, params = _brick_lines(h, w, depth, rng)
        f = f * lines
        record |= params
    stain_f = 1.0 - stains[..., None] * (absorb / float(luma(absorb)) if colour else np.ones(3, np.float32))
    return np.clip(f[..., None] * stain_f, 0.1, None).astype(np.float32), record


# ---------------------------------------------------------------------------------------------- the cast shadow
def light_direction(angle_deg: float, azimuth_deg: float) -> np.ndarray:
    """The light's rays in the camera frame (x right, y up, z forward): ``angle_deg`` off the camera's axis,
    falling towards ``azimuth_deg`` across it (0 right, -90 down)."""
    a, b = math.radians(angle_deg), math.radians(azimuth_deg)
    return np.array([math.sin(a) * math.cos(b), math.sin(a) * math.sin(b), math.cos(a)])


def cast_on_wall(points: np.ndarray, wall_z: float, ray: np.ndarray) -> np.ndarray:
    """Where the rays through (..., 3) camera-frame points meet the wall z = ``wall_z``: (..., 3), camera frame."""
    return points + ((wall_z - points[..., 2:3]) / ray[2]) * ray


def disc_kernel(diameter: float) -> np.ndarray | None:
    """An anti-aliased uniform disc of ``diameter`` px, summing to 1 (a round light's penumbra); None below 0.5."""
    if diameter < 0.5:
        return None
    r = diameter / 2.0
    n = int(math.ceil(r)) + 1
    y, x = np.mgrid[-n:n + 1, -n:n + 1].astype(np.float32)
    k = np.clip(r + 0.5 - np.hypot(x, y), 0.0, 1.0)
    return (k / k.sum()).astype(np.float32)


def shadow_geometry(
    points: np.ndarray, mid: np.ndarray, intrinsics: np.ndarray, *, angle_deg: float, distance_m: float,
    size_deg: float, rng: np.random.Generator,
) -> dict:
    """A shadow cast by parallel light on the wall behind the fall, from the geometry.

    The wall is the plane square to the camera's axis (as the flat wall in the picture is), ``distance_m`` behind
    the object's farthest point over the clip, so that is the gap where the object comes closest. The light falls
    ``angle_deg`` off the camera's axis, towards a random azimuth from the side to straight down (a lamp or a
    window above or beside). A point at gap g from the wall casts its shadow g·tan(angle) off it on the wall. The
    penumbra of a light of angular diameter ``size_deg`` is a disc of g·2·tan(size/2)/cos(angle) on the wall,
    taken at the object's centre each frame. The shadow darkens the wall by 15-60%.

    points : (n, s, k, 3) the outline at every exposure sample, camera frame (x right, y up, z forward), m
    mid : (n, k, 3) the outline at mid-exposure
    intrinsics : (3, 3) camera frame to image px

    Returns
    -------
    dict: ``darkness``, ``azimuth_deg``, ``wall_z`` (m), ``gaps_m`` (n,) from the object's centre to the wall,
    ``polys`` (n, s, k, 2) and ``mid`` (n, k, 2) the shadow's image outlines, ``penumbra_px`` (n,) the disc's diameter
    """
    darkness = float(rng.uniform(0.15, 0.6))
    azimuth = float(rng.uniform(-180.0, 0.0))
    ray = light_direction(angle_deg, azimuth)
    wall_z = float(points[..., 2].max()) + distance_m

    def image(p: np.ndarray) -> np.ndarray:
        q = p @ intrinsics.T
        return q[..., :2] / q[..., 2:3]

    gaps = wall_z - mid[..., 2].mean(axis=1)
    wall_disc = gaps * 2.0 * math.tan(math.radians(size_deg) / 2.0) / math.cos(math.radians(angle_deg))
    return {"darkness": darkness, "azimuth_deg": azimuth, "wall_z": wall_z, "gaps_m": gaps,
            "polys": image(cast_on_wall(points, wall_z, ray)), "mid": image(cast_on_wall(mid, wall_z, ray)),
            "penumbra_px": intrinsics[0, 0] * wall_disc / wall_z}


# ---------------------------------------------------------------------------------------------- the options
#: Ranges of the appearance options: (low, high, unit as a message spells it).
RANGES = {"texture_contrast": (0.0, 0.9, ""), "tone": (0.05, 5.0, ""), "wall_level": (5.0, 235.0, " DN"),
          "wall_texture": (0.0, 0.5, ""), "light_angle": (0.0, 75.0, " deg"), "wall_distance": (0.0, 1.0, " m"),
          "light_size": (0.0, 30.0, " deg")}


def check_looks(looks: dict, camera: dict, mix: tuple[str, ...]) -> dict:
    """The appearance options given (``looks``, none None), checked, with a cast shadow's missing parts filled in
    (unless ``mix`` draws them per clip); a cast shadow turns ``camera["shadow"]`` on, and refuses it False."""
    out: dict = {}
    if "texture" in looks:
        out["texture"] = check_choice("texture", str(looks["texture"]), TEXTURES)
    for k, (lo, hi, unit) in RANGES.items():
        if k in looks:
            v = looks[k]
            if isinstance(v, bool) or not isinstance(v, (int, float, np.number)) or not lo <= float(v) <= hi:
                shown = repr(v) if isinstance(v, str) else v
                raise InputError(f"{k} must be a number from {lo:g} to {hi:g}{unit}; got {shown}", parameter=k)
            out[k] = float(v)
    if "texture_contrast" in looks and out.get("texture", "none") == "none" and "texture" not in mix:
        raise InputError("texture_contrast sets the contrast of a texture; give texture=veins, stripes or blotches "
                         "too", parameter="texture_contrast")
    geometry = [k for k in ("light_angle", "wall_distance", "light_size") if k in looks]
    if geometry:
        if camera.get("shadow") is False:
            raise InputError(f"{geometry[0]} places a cast shadow; it cannot go with shadow=False",
                             parameter=geometry[0])
        camera["shadow"] = True
        for k, default in (("light_angle", LIGHT_ANGLE), ("wall_distance", WALL_DISTANCE),
                           ("light_size", LIGHT_SIZE)):
            if k not in out and k not in mix:
                out[k] = default
    return out


# ---------------------------------------------------------------------------------------------- the hard mix
#: The conditions the ``hard`` preset draws for every clip (unless given explicitly).
MIXABLE = ("color", "texture", "texture_contrast", "tone", "wall_level", "wall_texture", "light_angle",
           "wall_distance", "light_size")


def mix_draw(kind: str, size_m: float, rng: np.random.Generator) -> dict:
    """One clip's hard appearance: a dark object on a mid-grey to light wall, a light one on a dark wall, or the
    object's own tones on its wall (a third each); a texture (15% none) of contrast 0.35-0.8; a wall texture of
    0-0.35; a shadow of light 10-50 deg off the camera's axis, of 0.5-12 deg, the object 0.2-2.5 of its size
    (``size_m``) from the wall; a colour or a grey camera (half each). Every number is drawn, used or not, so one
    condition given explicitly leaves the others' draws alone."""
    scene = int(rng.integers(3))
    color = bool(rng.random() < 0.5)
    textures = ("veins", "stripes", "blotches") if kind == "leaf" else ("stripes", "blotches")
    pick, plain = int(rng.integers(len(textures))), bool(rng.random() < 0.15)
    contrast = float(rng.uniform(0.35, 0.8))
    dark_tone, dark_wall = float(rng.uniform(0.25, 0.6)), float(rng.uniform(90.0, 200.0))
    light_tone, light_wall = float(rng.uniform(1.5, 3.5)), float(rng.uniform(15.0, 45.0))
    wall_texture = float(rng.uniform(0.0, 0.35))
    angle, gap, size = float(rng.uniform(10.0, 50.0)), float(rng.uniform(0.2, 2.5)), float(rng.uniform(0.5, 12.0))
    tone, wall = [(dark_tone, dark_wall), (light_tone, light_wall), (None, None)][scene]
    return {"color": color, "texture": "none" if plain else textures[pick], "texture_contrast": _r(contrast),
            "tone": None if tone is None else _r(tone), "wall_level": None if wall is None else _r(wall),
            "wall_texture": _r(wall_texture), "light_angle": _r(angle), "wall_distance": _r(gap * size_m),
            "light_size": _r(size)}
