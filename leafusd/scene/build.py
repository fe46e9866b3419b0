"""``build_tracks`` and its steps: leaves placed on their layers, their chains played (:mod:`.chains`), the
wind added, the motion brought to the world, landed on the ground, and the card turned to show the pattern's
angle, size and side (see :mod:`leafusd.scene` for the world, the units, the layers and the sides).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from ..errors import InputError
from ..memory import Need, refuse_over_limit
from .chains import draw_chains, play_chains, played_patterns, prepare_patterns
from .model import SceneConfig, Species, Tracks

FLIP_FRAMES = 5  # output frames over which a tilt-mode card turns over
#: Output frames over which a sprite-mode card turns over, centred between the frames of the paper's swap. Over 1, so
#: no key-to-key turn is half a revolution (which way a player turns would be undefined); under 2, so each frame keeps
#: the paper's side even when swaps follow frame after frame. At 1.25 a frame's turn is at most 36 degrees off its
#: side's 0 or 180 (:func:`sprite_turns`): with a view slanted less than 54 degrees off the card's axis (the
#: default camera's frame corners are 36.6 degrees off its axis), the side facing the camera is the paper's.
SPRITE_TURN_FRAMES = 1.25
#: What building the tracks holds at its peak, per leaf and output frame (measured with tracemalloc: 280 B), and
#: the most it may hold: a scene over the budget is refused before any work, with the figure.
BYTES_PER_LEAF_FRAME = 300
#: And per output frame whatever the leaves' number (the wind, the chains' timelines: peak RSS 490 B a frame
#: measured at 1 and 8 leaves over 60,000 frames): a 3.6M-frame shot of one leaf is refused, not built for minutes.
BYTES_PER_FRAME = 512
#: Flat layers: how far (m) each layer's plane stands behind the one before. Under the orthographic camera depth
#: changes no size, so the gap only orders the drawing; 1 cm keeps it far above depth-buffer precision at d_0.
FLAT_LAYER_GAP = 0.01


def wind_field(cfg: SceneConfig, times: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Wind velocity at ``times`` (s): (F, 2) m/s, the constant wind plus raised-cosine gusts at random times."""
    w = np.tile(np.asarray(cfg.wind, dtype=np.float64), (len(times), 1))
    if cfg.gusts:
        centres = rng.uniform(0.0, cfg.duration, cfg.gusts)
        for c in centres:
            u = np.clip((times - c) / cfg.gust_duration, -0.5, 0.5)
            w += np.asarray(cfg.gust_velocity)[None] * (0.5 + 0.5 * np.cos(2 * np.pi * u))[:, None]
    return w


def quat_z(theta_deg: np.ndarray) -> np.ndarray:
    """Quaternions (w, x, y, z) of rotations by ``theta`` degrees about +Z. (..., 4)"""
    h = np.radians(theta_deg) / 2.0
    z = np.zeros_like(h)
    return np.stack([np.cos(h), z, z, np.sin(h)], axis=-1)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (w, x, y, z) quaternions, broadcast."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw], axis=-1)


def frame_extent(cfg: SceneConfig, depth: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Half width and half height (m) of the camera's frame at ``depth``."""
    half_h = depth * np.tan(np.radians(cfg.fov) / 2.0)
    return half_h * cfg.aspect, half_h


# ---------------------------------------------------------------------------------------------- build_tracks steps
class Placement(NamedTuple):
    """Where and when each of L leaves enters the shot (drawn by :func:`place_leaves`)."""

    species: np.ndarray  # (L,) int64, index into SceneConfig.species
    layer: np.ndarray  # (L,) int64
    coefficient: np.ndarray  # (L,) float64, c_k of the leaf's layer
    world_scale: np.ndarray  # (L,) float64, what its card and motion are scaled by in the world (flat: c_k)
    speed: np.ndarray  # (L,) float64, the species' motion coefficient
    depth: np.ndarray  # (L,) float64, metres in front of the camera
    appear: np.ndarray  # (L,) int64, first visible frame
    x0: np.ndarray  # (L,) float64, metres, where it appears
    y0: np.ndarray  # (L,) float64, metres



class Motion(NamedTuple):
    """World motion of L leaves over F output frames, before the sides and the card's orientation."""

    x: np.ndarray  # (L, F) float64, metres
    y: np.ndarray  # (L, F) float64, metres, up
    vx: np.ndarray  # (L, F) float64, m/s
    vy: np.ndarray  # (L, F) float64, m/s
    swing: np.ndarray  # (L, F) float64, m/s, the leaf's own horizontal velocity, without wind
    values: np.ndarray  # (L, F, 5) float64, pattern features (theta, l1, l2, dx, dy) at each frame
    alive: np.ndarray  # (L, F) bool, at or after the leaf's first frame


def card_sizes(species: list[Species], *, rest_length: float, pixel_size: float) -> np.ndarray:
    """Length and width (m) of each species' card, (S, 2) float64: the samples' rest length times the species'
    ``size``, and its sprite's aspect across."""
    card_len = np.array([s.size for s in species]) * rest_length * pixel_size
    return np.stack([card_len, card_len * np.array([s.aspect for s in species])], axis=1)


def place_leaves(cfg: SceneConfig, *, planes: np.ndarray, coefficients: np.ndarray, world_scale: np.ndarray,
                 frame_depth: float | None, card_length: np.ndarray, rng: np.random.Generator) -> Placement:
    """Draw each leaf's species, layer, depth, first frame and first position.

    ``appear.at_start`` of the leaves are inside the frame at frame 0; the others appear just above the frame (a
    card's length above it) at a random frame before ``appear.window`` of the shot.

    Parameters
    ----------
    planes, coefficients, world_scale : (K,) float64
        Depth (m) each layer's leaves stand at, its screen coefficient, and its world scale (:func:`layer_planes`).
    frame_depth : float or None
        The depth whose frame the leaves are spread over: None for each leaf's own (a perspective camera), or the
        one plane an orthographic camera frames.
    card_length : (S,) float64
        Card length of each species, metres.
    rng
        Draws, in this order: species, layer, depth jitter, who starts inside, first frame, x, y.
    """
    n, frames = cfg.leaves, cfg.frames
    weights = np.array([s.weight for s in cfg.species])
    species = rng.choice(len(cfg.species), size=n, p=weights / weights.sum())
    layer = rng.integers(0, len(planes), size=n)
    c, scale = coefficients[layer], world_scale[layer]
    speed = np.array([s.speed for s in cfg.species])[species]
    # jitter within a layer, less than the gap to the next, so the layers' order holds
    depth = planes[layer] + rng.uniform(-0.1, 0.1, n) * np.diff(np.r_[planes, planes[-1] + 1.0]).min()
    half_w, half_h = frame_extent(cfg, depth if frame_depth is None else np.full(n, frame_depth))
    top = cfg.camera_height + half_h
    bottom = np.maximum(cfg.camera_height - half_h, cfg.ground)
    starts_inside = rng.random(n) < cfg.at_start
    appear = np.where(starts_inside, 0, np.floor(rng.uniform(0, cfg.appear_window, n) * frames)).astype(np.int64)
    margin = card_length[species] * scale
    x0 = rng.uniform(-1.1, 1.1, n) * half_w
    y0 = np.where(starts_inside, rng.uniform(bottom, top), top + margin)
    return Placement(species, layer, c, scale, speed, depth, appear, x0, y0)


def to_world(placed: Placement, values: np.ndarray, moved: np.ndarray, wind: np.ndarray, *, pixel_size: float,
             capture_fps: float, slow_motion: float, fps: float) -> Motion:
    """Pattern motion to world motion: pixels to metres and image y down to world Y up, scaled by the species'
    speed and the layer's world scale, plus the wind (scaled by the world scale too) since the leaf appeared.

    Parameters
    ----------
    values : (L, F, 5) float64
        Features at each output frame (:func:`play_chains`).
    moved : (L, F, 2) float64
        Capture pixels moved since the leaf appeared.
    wind : (F, 2) float64
        Wind velocity at each output frame, m/s (:func:`wind_field`).
    pixel_size : float
        Metres per capture pixel.
    capture_fps, slow_motion, fps : float
        Capture frame rate, the scene's slow motion and its output frame rate.
    """
    c, appear = placed.world_scale, placed.appear
    k = (c * placed.speed * pixel_size)[:, None]
    wind_cum = np.concatenate([np.zeros((1, 2)), np.cumsum(wind[:-1], axis=0) / fps])  # ∫ wind dt at frames
    since = wind_cum[None] - wind_cum[appear][:, None]  # (L, F, 2) wind travel since appearing
    alive = np.arange(values.shape[1])[None, :] >= appear[:, None]
    x = placed.x0[:, None] + k * moved[..., 0] + c[:, None] * since[..., 0] * alive
    y = placed.y0[:, None] - k * moved[..., 1] + c[:, None] * since[..., 1] * alive
    to_mps = k * capture_fps / slow_motion
    swing = to_mps * values[..., 3] * alive
    vx = swing + c[:, None] * wind[None, :, 0] * alive
    vy = (-to_mps * values[..., 4] + c[:, None] * wind[None, :, 1]) * alive
    return Motion(x, y, vx, vy, swing, values, alive)


def land_on_ground(motion: Motion, *, ground: float, landing: str) -> tuple[Motion, np.ndarray, np.ndarray]:
    """Stop each leaf at the first frame it is at or below the ground: from then on it stays where it landed,
    still, in the pose it had (``landing = "rest"``), or is hidden (``"remove"``).

    Returns
    -------
    motion : Motion
        With every landed frame held.
    land : (L,) int64
        The frame each leaf lands, -1 if it does not in the shot.
    visible : (L, F) bool
        Appeared, and not removed.
    """
    x, y, alive = motion.x, motion.y, motion.alive
    n, frames = x.shape
    f = np.arange(frames)[None, :]
    below = (y <= ground) & alive
    land = np.where(below.any(axis=1), below.argmax(axis=1), -1)
    landed = (land[:, None] >= 0) & (f >= land[:, None])
    hold = np.where(land >= 0, land, frames - 1)
    rows = np.arange(n)[:, None]
    held = Motion(
        x=np.where(landed, x[rows, hold[:, None]], x),
        y=np.where(landed, ground, y),
        vx=np.where(landed, 0.0, motion.vx),
        vy=np.where(landed, 0.0, motion.vy),
        swing=np.where(landed, 0.0, motion.swing),
        values=np.where(landed[..., None], motion.values[rows, hold[:, None]], motion.values),
        alive=alive,
    )
    return held, land, alive & ~(landed & (landing == "remove"))


def choose_sides(swing: np.ndarray, *, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """The side each leaf shows: a random one first, swapped wherever the swing changes sign between output frames
    (as in the paper; a zero swing keeps the previous sign).

    Parameters
    ----------
    swing : (L, F) float64
        The leaf's own horizontal velocity.
    rng
        Draws the first side.

    Returns
    -------
    front : (L, F) bool
        The front is shown.
    flips : (L, F) bool
        The side swaps at this frame (never at frame 0).
    """
    n, frames = swing.shape
    sign = np.sign(swing)
    for j in range(1, frames):
        sign[:, j] = np.where(sign[:, j] == 0, sign[:, j - 1], sign[:, j])
    flips = np.zeros((n, frames), dtype=bool)
    flips[:, 1:] = (sign[:, 1:] * sign[:, :-1]) < 0
    front = (rng.random(n) < 0.5)[:, None] ^ (np.cumsum(flips, axis=1) % 2 == 1)
    return front, flips


def orient_sprite(values: np.ndarray, world_scale: np.ndarray, rest: np.ndarray, front: np.ndarray,
                  flips: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Sprite mode: the card turns by theta about the view axis and is resized by ``l1 / rest_l1`` and
    ``l2 / rest_l2``; the sides swap as chosen, each by a quick turn about the card's long axis
    (:func:`sprite_turns`).

    Parameters
    ----------
    values : (L, F, 5) float64
        theta (degrees), l1, l2 (capture pixels), dx, dy.
    world_scale : (L,) float64
        What each leaf's card is scaled by in the world (:attr:`Placement.world_scale`).
    rest : (2,) float64
        The samples' rest l1 and l2, capture pixels.
    front, flips : (L, F) bool
        From :func:`choose_sides`.

    Returns
    -------
    orientation : (L, F, 4) float64
        Unit quaternions (w, x, y, z).
    scale : (L, F, 3) float64
        Of the species' card.
    front : (L, F) bool
        The side shown.
    """
    c = world_scale[:, None]
    cz = c * np.ones((1, values.shape[1]))
    scale = np.stack([c * values[..., 1] / rest[0], c * values[..., 2] / rest[1], cz], axis=-1)
    half = sprite_turns(front, flips) / 2.0
    zero = np.zeros_like(half)
    orientation = quat_mul(quat_z(values[..., 0]), np.stack([np.cos(half), np.sin(half), zero, zero], axis=-1))
    return orientation, scale, front


def sprite_turns(front: np.ndarray, flips: np.ndarray) -> np.ndarray:
    """The sprite card's turn about its long axis, radians (L, F) float64: 0 while the front faces the camera, pi
    while the back does, and each swap at frame f a ramp over ``SPRITE_TURN_FRAMES`` frames centred on f - 1/2.
    With a ramp under 2 frames, the turn at a frame is off its side's 0 or pi by at most ``2 lag pi`` (``lag`` of a
    half turn still to come from the swap at that frame, and ``lag`` already made of one at the next, ``lag = 1/2 -
    1/(2 SPRITE_TURN_FRAMES)``, 0.1 at 1.25): the side facing the view axis at every frame is ``front``.

    Parameters
    ----------
    front, flips : (L, F) bool
        From :func:`choose_sides`.
    """
    side = (~front).astype(np.float64)  # 0 front, 1 back, in half turns
    step = np.zeros_like(side)
    step[:, 1:] = np.where(flips[:, 1:], np.diff(side, axis=1), 0.0)
    ahead = np.zeros_like(step)  # the swap at the next frame, already under way
    ahead[:, :-1] = step[:, 1:]
    lag = 0.5 - 0.5 / SPRITE_TURN_FRAMES  # how much of a swap is still to come at its own frame
    return np.pi * (side - lag * step + lag * ahead)


def orient_tilt(values: np.ndarray, world_scale: np.ndarray, rest: np.ndarray, front: np.ndarray,
                flips: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tilt mode: the card turns by theta about the view axis and tilts about its principal axis by
    ``arccos(l2 / rest_l2)``, past 90° while its back is shown; each turn-over is spread over ``FLIP_FRAMES``
    output frames, so the angle never jumps. Its length is resized by ``l1 / rest_l1``, its width not at all.

    Parameters and returns as :func:`orient_sprite`; ``front`` is returned as the side that faces the camera.
    """
    c = world_scale[:, None]
    cz = c * np.ones((1, values.shape[1]))
    lean = np.arccos(np.clip(values[..., 2] / rest[1], 0.0, 1.0))
    tilt = spread_turn_overs(np.where(front, lean, np.pi - lean), flips)
    half = tilt / 2.0
    zero = np.zeros_like(half)
    orientation = quat_mul(quat_z(values[..., 0]), np.stack([np.cos(half), np.sin(half), zero, zero], axis=-1))
    scale = np.stack([c * values[..., 1] / rest[0], cz, cz], axis=-1)
    return orientation, scale, np.cos(tilt) >= 0


def spread_turn_overs(tilt: np.ndarray, flips: np.ndarray) -> np.ndarray:
    """Replace each turn-over step of ``tilt`` (L, F) float64 radians, at the frames ``flips`` (L, F) bool, by a
    ramp over the ``FLIP_FRAMES`` frames from the flip on. Returns (L, F) float64."""
    steps = np.zeros_like(tilt)
    steps[:, 1:] = np.where(flips[:, 1:], np.diff(tilt, axis=1), 0.0)
    total = np.cumsum(steps, axis=1)
    delayed = np.zeros_like(total)
    delayed[:, FLIP_FRAMES:] = total[:, :-FLIP_FRAMES]
    return tilt - total + np.cumsum((total - delayed) / FLIP_FRAMES, axis=1)


#: How the card shows the pattern's angle and size, by ``SceneConfig.mode`` (see "Sides" in :mod:`leafusd.scene`).
MODES = {"sprite": orient_sprite, "tilt": orient_tilt}
#: What ``SceneConfig.landing`` can say.
LANDINGS = ("rest", "remove")


def perspective_planes(depths: np.ndarray, coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Perspective layers: each at its own depth, at world scale 1 (the camera makes ``c_k``)."""
    return depths.copy(), np.ones_like(depths)


def flat_planes(depths: np.ndarray, coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat layers: all at ``d_0``, each ``FLAT_LAYER_GAP`` behind the one before, scaled by ``c_k`` in the world."""
    return depths[0] + FLAT_LAYER_GAP * np.arange(len(depths)), coefficients.copy()


#: Where the layers stand and what scales their leaves in the world, by ``SceneConfig.layer_mode``: each takes the
#: layers' depths and coefficients, (K,) float64, and gives each layer's plane depth and world scale, (K,) float64.
LAYER_MODES = {"perspective": perspective_planes, "flat": flat_planes}


def camera_of(cfg: SceneConfig) -> dict:
    """The exported camera: perspective, or (flat layers) orthographic, framing what the perspective camera frames
    at the nearest layer's depth."""
    camera = {"position": [0.0, cfg.camera_height, 0.0], "fov": cfg.fov, "aspect": cfg.aspect,
              "projection": "perspective"}
    if cfg.layer_mode == "flat":
        camera |= {"projection": "orthographic",
                   "half_height": float(cfg.depths[0] * np.tan(np.radians(cfg.fov) / 2.0))}
    return camera

#: How to give the pixel size: what ``leafusd extract``'s warning and the refusal to build a scene without one say.
PIXEL_SIZE_HOWTO = ("give it when extracting, leafusd extract --pixel-size M, or set the scene key pixel_size = M "
                    "(M metres per capture pixel: film a ruler where the leaves fall and divide its length in metres "
                    "by its length in pixels in that frame; see Filming, 'The pixel size')")


def _checked(patterns: dict, cfg: SceneConfig) -> tuple[float, np.ndarray, np.ndarray]:
    """The scene's pixel size, layer depths and coefficients, once its options are known to make sense."""
    what = f"leaves: {cfg.leaves} leaves over {cfg.frames} frames"
    refuse_over_limit([Need(what, cfg.frames * (cfg.leaves * BYTES_PER_LEAF_FRAME + BYTES_PER_FRAME))], what=what,
                      remedy=("use fewer leaves, a shorter duration or a lower fps", "leaves"))
    pixel_size = cfg.pixel_size or patterns.get("pixel_size")
    if not pixel_size:
        raise InputError("pixel_size: the patterns do not say how large a capture pixel is, so the scene cannot be "
                         f"sized in metres; {PIXEL_SIZE_HOWTO}")
    if not cfg.species:
        raise InputError("species: the scene has no species")
    depths = np.asarray(cfg.depths, dtype=np.float64)
    coeff = cfg.layer_coefficients
    if len(coeff) != len(depths):
        raise InputError(f"layers.coefficients: {len(coeff)} values for {len(depths)} layers")
    if cfg.mode not in MODES:
        raise InputError(f"mode: {cfg.mode!r} is not one of {list(MODES)}")
    if cfg.layer_mode not in LAYER_MODES:
        raise InputError(f"layers.mode: {cfg.layer_mode!r} is not one of {list(LAYER_MODES)}")
    if cfg.landing not in LANDINGS:
        raise InputError(f"ground.landing: {cfg.landing!r} is not one of {list(LANDINGS)}")
    return pixel_size, depths, coeff


def build_tracks(patterns: dict, cfg: SceneConfig) -> Tracks:
    """The scene's per-leaf tracks. The same patterns, config and seed give identical tracks.

    The steps: :func:`place_leaves`, :func:`draw_chains` and :func:`play_chains`, :func:`wind_field`,
    :func:`to_world`, :func:`land_on_ground`, :func:`choose_sides`, then the mode's ``MODES`` entry
    (:func:`orient_sprite` or :func:`orient_tilt`) turns the features into the card's orientation and scale.

    Raises
    ------
    InputError
        The patterns cannot fill the shot (they do not fall), the scale is unknown, or an option is not one
        this knows.
    """
    pixel_size, depths, coeff = _checked(patterns, cfg)
    orient = MODES[cfg.mode]
    ps = prepare_patterns(patterns)
    capture_fps = float(patterns["fps"])
    rest = np.asarray(patterns["rest_size"], dtype=np.float64)
    per_output = capture_fps / (cfg.fps * cfg.slow_motion)  # capture frames per output frame

    # every draw comes from this one generator, in this order, so a seed gives one scene
    rng = np.random.default_rng([cfg.seed, 4])
    card = card_sizes(cfg.species, rest_length=rest[0], pixel_size=pixel_size)
    planes, world_scale = LAYER_MODES[cfg.layer_mode](depths, coeff)
    frame_depth = float(depths[0]) if cfg.layer_mode == "flat" else None  # what the orthographic camera frames
    placed = place_leaves(cfg, planes=planes, coefficients=coeff, world_scale=world_scale, frame_depth=frame_depth,
                          card_length=card[:, 0], rng=rng)
    chains = draw_chains(ps, placed.appear, frames=cfg.frames, per_output=per_output, rng=rng)
    values, moved = play_chains(ps, chains)
    wind = wind_field(cfg, np.arange(cfg.frames) / cfg.fps, rng)
    motion = to_world(placed, values, moved, wind, pixel_size=pixel_size, capture_fps=capture_fps,
                      slow_motion=cfg.slow_motion, fps=cfg.fps)
    motion, land, visible = land_on_ground(motion, ground=cfg.ground, landing=cfg.landing)
    front, flips = choose_sides(motion.swing, rng=rng)
    orientation, scale, front = orient(motion.values, placed.world_scale, rest, front, flips)

    x, y = motion.x, motion.y
    position = np.stack([x, y, np.broadcast_to(-placed.depth[:, None], x.shape)], axis=-1)
    velocity = np.stack([motion.vx, motion.vy, np.zeros_like(motion.vx)], axis=-1)
    camera = camera_of(cfg)
    return Tracks(
        fps=cfg.fps, mode=cfg.mode, ids=[f"leaf_{i:04d}" for i in range(cfg.leaves)], species=placed.species,
        layer=placed.layer, coefficient=placed.coefficient, appear=placed.appear, land=land,
        patterns=played_patterns(ps, chains), position=position, orientation=orientation, scale=scale,
        velocity=velocity, swing=motion.swing, visible=visible, front=front, card=card, camera=camera,
        depths=depths, coefficients=coeff, layer_mode=cfg.layer_mode, planes=planes, world_scale=placed.world_scale,
    )
