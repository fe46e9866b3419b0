"""What a real camera adds, and the appearance of the object and the wall: the :class:`Conditions` of a run, its
presets, and what each condition draws for a clip from its own generator (the wall's colour, an offset shadow,
mains flicker, camera shake, the intruding hand)."""

from __future__ import annotations

import colorsys
import math
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError, check_choice
from . import appearance
from .params import EXPOSURE, EXPOSURE_SAMPLES, KINDS, MARGIN_PX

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

    :func:`make_conditions` builds one from a preset and overrides, every value checked; one built directly has
    its camera's ranges checked (flicker, shake, exposure).
    """

    color: bool = False
    shadow: bool = False
    flicker: float = 0.0
    shake: float = 0.0
    exposure: float = EXPOSURE
    intruder: bool = False
    preset: str = "clean"
    texture: str = "none"
    texture_contrast: float = appearance.TEXTURE_CONTRAST
    tone: float | None = None
    wall_level: float | None = None
    wall_texture: float = 0.0
    light_angle: float | None = None
    wall_distance: float | None = None
    light_size: float | None = None
    mix: tuple[str, ...] = ()

    def __post_init__(self):
        # the camera's ranges; make_conditions checks the appearance options, which need the preset's mix
        if not 0.0 <= self.flicker <= MAX_FLICKER:
            raise InputError(f"flicker must be a fraction from 0 to {MAX_FLICKER} (e.g. 0.06 for 6%); "
                             f"got {self.flicker:g}", parameter="flicker")
        if not 0.0 <= self.shake <= MAX_SHAKE:
            raise InputError(f"shake must be from 0 to {MAX_SHAKE:g} px; got {self.shake:g}", parameter="shake")
        if not 0.0 < self.exposure <= 1.0:
            raise InputError("exposure must be in (0, 1], the fraction of the frame interval the shutter is open; "
                             f"got {self.exposure:g}", parameter="exposure")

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


#: No condition at all: the clean footage (the default of the functions that take conditions).
CLEAN = Conditions()

PRESETS: dict[str, dict] = {
    "clean": {},
    "real": {"color": True, "shadow": True, "flicker": 0.06, "shake": 1.0, "exposure": 0.5},
    "hard": {"shadow": True, "flicker": 0.06, "shake": 1.0, "exposure": 0.5, "mix": appearance.MIXABLE},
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
    (``appearance.LIGHT_ANGLE``, ``WALL_DISTANCE``, ``LIGHT_SIZE``) unless the preset draws them.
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
    checked = appearance.check_looks(looks, camera, mix)  # first: a cast shadow turns the shadow on
    cond = Conditions(**camera, preset=preset, **checked)
    return replace(cond, mix=mix) if mix else cond


def clip_conditions(cond: Conditions, kind: str, rng: np.random.Generator) -> Conditions:
    """The conditions of one clip: what ``cond.mix`` names, drawn from ``rng`` (:func:`appearance.mix_draw`);
    without a shadow, no light is drawn."""
    if not cond.mix:
        return cond
    drawn = appearance.mix_draw(kind, float(np.mean(KINDS[kind].size_m)), rng)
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
