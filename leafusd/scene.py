"""Scene synthesis: from generated patterns to many falling leaves (the paper's sections 4 and 5).

Arrays in, arrays out: :func:`build_tracks` turns a patterns document and a :class:`SceneConfig` into per-leaf
animation tracks in world units over the output frame rate. Both exporters and the compositor consume them.

World and camera
----------------
The world is Y-up, in metres. The camera stands at ``(0, camera.height, 0)`` and looks along -Z with a vertical
field of view ``camera.fov``. Layer ``k`` lies at depth ``d_k`` in front of it (``z = -d_k``); its part of the frame
spans ``camera.height ± d_k·tan(fov/2)`` vertically and ``aspect`` times that horizontally.

Units and time
--------------
Pattern values are capture pixels per capture frame. ``pixel_size`` (metres per capture pixel) turns pixels into
metres; the capture fps turns frames into seconds. Image y grows downwards, world Y upwards. Output frame ``f`` is
at time ``f / fps``; one second of capture is ``slow_motion`` seconds of animation. A pattern plays at its own
pace (``frames_per_neuron``): it is first resampled from neurons to capture frames.

Layers
------
Each leaf lies on one layer ``k`` at depth ``d_k``, with the paper's screen-space coefficient ``c_k`` (by default
``c_k = d_0 / d_k``): a leaf on layer ``k`` looks ``c_k`` times as large and moves ``c_k`` times as fast on screen
as one on layer 0. ``layers.mode`` says how the world gives that picture (``LAYER_MODES``):

- ``perspective`` (the default): the world stays physical. A species has one card size at every depth, and the
  pattern motion and the wind have one world speed at every depth; the perspective camera alone makes a far leaf
  ``d_0 / d_k`` as large and as fast on screen.
- ``flat``: the paper's own 2.5-D picture, for orthographic cameras and 2-D engines. Every layer's plane stands at
  ``d_0``, layer ``k`` ``FLAT_LAYER_GAP`` behind layer ``k - 1`` (so every viewer draws the layers far to near),
  and its cards, motion and wind are scaled by ``c_k`` in the world. The camera is orthographic, framing what the
  perspective camera frames at ``d_0``, so depth changes no size.

A species' ``speed`` multiplies the motion in both modes, and its ``size`` the card.

Long falls
----------
Patterns are chained. At each join the next pattern is drawn among the ``CANDIDATES`` that have a run of ``w``
frames, early in them, nearest (normalised feature space) to the current pattern's last ``w`` frames; it is entered
there, and the ``w`` frames are cross-faded (smoothstep weights), so velocity and angle change no faster than
between consecutive frames of the samples. A leaf lands on
the ground plane and rests there still, or is removed, as ``ground.landing`` says.

Sides
-----
In ``sprite`` mode the card is rotated by theta about the view axis and resized by ``l1 / rest_l1`` and
``l2 / rest_l2``; its front and back swap wherever the sign of its own horizontal motion (the swing, without wind)
changes between output frames, as in the paper. The swap is a turn of the card about its long axis
(:func:`sprite_turns`), so one transform carries it and engines show the side by back-face culling: the turn
crosses edge-on halfway between the frames, and at every output frame the side facing the camera is the paper's.
In ``tilt`` mode the card is not squashed across: it tilts about its principal axis by ``arccos(l2 / rest_l2)``,
past 90° while its back is shown, so it turns over physically; the turn is spread over ``FLIP_FRAMES`` output
frames so the angle never jumps.

Wind
----
A constant wind plus raised-cosine gusts is added to the motion linearly (scaled by ``c_k`` in flat mode).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .errors import InputError
from .features import check_patterns, paced
from .memory import check_memory

CANDIDATES = 3  # next patterns drawn among the nearest this many
BLEND = 12  # capture frames cross-faded at a join (fewer for very short patterns)
#: Bytes of candidate windows the join search compares at once (a few such temporaries are alive together).
JOIN_SEARCH_BYTES = 32 * 2**20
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
#: Flat layers: how far (m) each layer's plane stands behind the one before. Under the orthographic camera depth
#: changes no size, so the gap only orders the drawing; 1 cm keeps it far above depth-buffer precision at d_0.
FLAT_LAYER_GAP = 0.01


@dataclass
class Species:
    """A kind of falling object (a scene file's ``[[species]]`` entry); its sprite's aspect comes from the image."""

    name: str
    sprite: Path | None
    sprite_back: Path | None = None
    size: float = 1.0
    speed: float = 1.0
    weight: float = 1.0
    aspect: float = 0.75  # card width over length, from the sprite


@dataclass
class LayerSpacing:
    """Depth layers spaced evenly from ``near`` to ``far`` (metres), as a scene file's ``[layers]`` gives them."""

    count: int = 5
    near: float = 4.0
    far: float = 9.0

    def depths(self) -> list[float]:
        """The layers' depths, nearest first."""
        return list(np.linspace(self.near, self.far, self.count)) if self.count > 1 else [self.near]


@dataclass
class SceneConfig:
    """A scene with every default filled in. These defaults are the scene file's: a key it leaves out keeps the
    field's default here (schemas/scene.schema.json states the same ones, and a test keeps them equal)."""

    name: str = "leaffall"
    seed: int = 0
    fps: float = 30.0
    duration: float = 10.0
    leaves: int = 100
    mode: str = "sprite"
    slow_motion: float = 1.0
    pixel_size: float | None = None
    camera_height: float = 1.5
    fov: float = 40.0
    aspect: float = 16.0 / 9.0
    ground: float = 0.0
    landing: str = "rest"
    depths: list[float] = field(default_factory=lambda: LayerSpacing().depths())
    coefficients: list[float] | None = None
    layer_mode: str = "perspective"
    at_start: float = 0.3
    appear_window: float = 0.8
    wind: tuple[float, float] = (0.0, 0.0)
    gusts: int = 0
    gust_velocity: tuple[float, float] = (1.5, 0.0)
    gust_duration: float = 1.5
    background: Path | None = None
    patterns_file: Path | None = None  # the scene's default input
    species: list[Species] = field(default_factory=list)

    @property
    def frames(self) -> int:
        return max(1, int(round(self.duration * self.fps)))

    @property
    def layer_coefficients(self) -> np.ndarray:
        if self.coefficients is not None:
            return np.asarray(self.coefficients, dtype=np.float64)
        d = np.asarray(self.depths, dtype=np.float64)
        return d[0] / d


@dataclass
class Tracks:
    """Per-leaf animation over output frames. Shapes: L leaves, F frames.

    position : (L, F, 3) float64, metres, world Y up
    orientation : (L, F, 4) float64, unit quaternions (w, x, y, z)
    scale : (L, F, 3) float64, of the species' card (length along local X, width along local Y, normal +Z)
    velocity : (L, F, 3) float64, m/s
    swing : (L, F) float64, the leaf's own horizontal velocity without wind, m/s (its sign picks the side)
    visible : (L, F) bool, appeared and not removed
    front : (L, F) bool, the front faces the camera (sprite mode: the paper's side, which the card turns to show)
    """

    fps: float
    mode: str
    ids: list[str]
    species: np.ndarray  # (L,) int, index into SceneConfig.species
    layer: np.ndarray  # (L,) int
    coefficient: np.ndarray  # (L,) float
    appear: np.ndarray  # (L,) int, first visible frame
    land: np.ndarray  # (L,) int, frame it reached the ground, -1 if it did not in the shot
    patterns: list[list[str]]
    position: np.ndarray
    orientation: np.ndarray
    scale: np.ndarray
    velocity: np.ndarray
    swing: np.ndarray
    visible: np.ndarray
    front: np.ndarray
    card: np.ndarray  # (S, 2) float, length and width of each species' card, metres
    camera: dict  # position, fov, aspect, projection; an orthographic camera's half_height (m)
    depths: np.ndarray  # (K,) float, each layer's depth d_k, metres
    coefficients: np.ndarray  # (K,) float, each layer's screen-space c_k
    layer_mode: str = "perspective"
    planes: np.ndarray | None = None  # (K,) float, the depth each layer's leaves stand at (flat: near d_0)
    world_scale: np.ndarray | None = None  # (L,) float, what a leaf's card and motion are scaled by (flat: c_k)

    @property
    def frames(self) -> int:
        return self.position.shape[1]

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.frames) / self.fps

    def exported_scale(self) -> np.ndarray:
        """The leaf scale that the exports write: ``scale``, and zero where the leaf is hidden. (L, F, 3)"""
        return self.scale * self.visible[..., None]

    def background_card(self, aspect_image: float) -> tuple[np.ndarray, float, float]:
        """Where the background plate stands: its centre (3,), width and height (m). It lies behind the deepest
        layer and covers the camera's frame, keeping the plate's aspect (cropped, not stretched)."""
        if self.camera.get("projection") == "orthographic":  # any depth behind the last plane frames the same
            depth = float(self.planes[-1]) + 1.0
            half_h = float(self.camera["half_height"])
        else:
            depth = float(self.depths[-1]) * 1.25 + 1.0
            half_h = depth * np.tan(np.radians(self.camera["fov"]) / 2.0)
        half_w = half_h * self.camera["aspect"]
        if half_w / half_h > aspect_image:
            w, h = 2 * half_w, 2 * half_w / aspect_image
        else:
            w, h = 2 * half_h * aspect_image, 2 * half_h
        return np.array([0.0, self.camera["position"][1], -depth]), w, h


def card_points(length: float, width: float) -> np.ndarray:
    """Corners of a card in its local XY plane, centred, length along X: (4, 3) float64, counter-clockwise."""
    a, b = length / 2.0, width / 2.0
    return np.array([[-a, -b, 0.0], [a, -b, 0.0], [a, b, 0.0], [-a, b, 0.0]])


def card_geometry(length: float, width: float, *, facing_back: bool = False) -> tuple:
    """A card in its local XY plane, length along X; the texture's u runs along X and v along Y (v up, as USD's
    ``st``; glTF's v runs down, so its writer flips it).

    ``facing_back`` makes the card face -Z (the back of a card that turns over, in tilt mode), with v mirrored so
    that, seen from behind, its texture reads as drawn.

    Returns
    -------
    points : (4, 3) float32, counter-clockwise seen from the side it faces
    st : (4, 2) float32
    normal : (3,) float32
    """
    pts = card_points(length, width)
    st = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    if facing_back:  # wind the other way, and mirror v: rolled over about X, the viewer sees Y reversed
        pts, st = pts[::-1], (np.array([0.0, 1.0]) + np.array([1.0, -1.0]) * st)[::-1]
    normal = np.array([0.0, 0.0, -1.0 if facing_back else 1.0])
    return pts.astype(np.float32), st.astype(np.float32), normal.astype(np.float32)


# ---------------------------------------------------------------------------------------------- patterns
@dataclass
class PatternSet:
    """Patterns resampled to capture frames, with the join table of the chain.

    segments : list of (n_p, 5) float64, theta re-centred, at capture frames
    """

    ids: list[str]
    segments: list[np.ndarray]
    candidates: np.ndarray  # (P, C) int, the patterns that can follow each, nearest first
    entry: np.ndarray  # (P, C) int, the frame of the candidate at which the cross-fade starts
    blend: int
    scale: np.ndarray  # (5,) per-dimension std used for the join distance
    atlas: _Atlas | None = None  # every piece a chain is made of, built once by prepare_patterns

    @property
    def lengths(self) -> np.ndarray:
        return np.array([len(s) for s in self.segments])


def prepare_patterns(doc: dict) -> PatternSet:
    """Pace every pattern and find, for each, the patterns (and the frames of them) that follow it most smoothly.

    The last ``w`` frames of pattern ``p`` are compared with every window of ``w`` frames in the first half of
    pattern ``q`` (normalised units, theta modulo 180); the best window is where ``q`` is entered.
    """
    check_patterns(doc, "patterns")  # each spans enough frames, and together they fall
    segments = [paced(p) for p in doc["patterns"]]
    shortest = min(len(s) for s in segments)
    w = max(1, min(BLEND, (shortest - 2) // 3))
    scale = np.concatenate(segments).std(axis=0)
    scale[scale == 0] = 1.0
    n_p = len(segments)
    tails = np.stack([s[-w:] for s in segments]) / scale  # (P, w, 5)
    dist = np.full((n_p, n_p), np.inf)
    entry = np.zeros((n_p, n_p), dtype=np.int64)
    for q, seg in enumerate(segments):
        last = len(seg) - 2 * w - 1  # leave at least one core frame after the cross-fade
        windows = np.lib.stride_tricks.sliding_window_view(seg[: last + w] / scale, (w, 5))[:, 0]  # (O, w, 5)
        # the tails in blocks, so the (block, O, w, 5) candidates stay near JOIN_SEARCH_BYTES whatever P and O
        block = max(1, JOIN_SEARCH_BYTES // (windows.size * 8))
        for p0 in range(0, n_p, block):
            t = tails[p0 : p0 + block]
            shift = 180.0 / scale[0] * np.round((t[:, None, -1, 0] - windows[None, :, 0, 0]) * scale[0] / 180.0)
            cand = windows[None].repeat(len(t), axis=0)
            cand[..., 0] += shift[..., None]
            d = np.linalg.norm(t[:, None] - cand, axis=3).mean(axis=2)  # (block, O)
            entry[p0 : p0 + block, q] = np.argmin(d, axis=1)
            dist[p0 : p0 + block, q] = d[np.arange(len(t)), entry[p0 : p0 + block, q]]
    k = min(CANDIDATES, n_p)
    candidates = np.argsort(dist, axis=1, kind="stable")[:, :k]
    ps = PatternSet([p["id"] for p in doc["patterns"]], segments, candidates,
                    np.take_along_axis(entry, candidates, axis=1), w, scale)
    ps.atlas = _atlas(ps)
    return ps


@dataclass
class _Atlas:
    """Every piece a chain is made of, end to end: pattern heads, and for every candidate join its cross-fade and
    the rest of the next pattern up to its own tail."""

    values: np.ndarray  # (A, 5) features per capture frame
    cum: np.ndarray  # (A, 2) cumulative dx, dy within the piece, up to and including each frame
    start: np.ndarray  # (pieces,) first row in values
    length: np.ndarray  # (pieces,)
    total: np.ndarray  # (pieces, 2) summed dx, dy of the piece
    theta_shift: np.ndarray  # (pieces,) what a join adds to theta from then on
    head: np.ndarray  # (P,) piece id of pattern p's head
    join: np.ndarray  # (P, C) piece id of the cross-fade from p into its c-th candidate
    core: np.ndarray  # (P, C) piece id of the rest of that candidate after the cross-fade


def _atlas(ps: PatternSet) -> _Atlas:
    w = ps.blend
    pieces, shifts = [], []
    s = np.arange(1, w + 1) / (w + 1)
    fade = (s * s * (3 - 2 * s))[:, None]  # smoothstep
    head = []
    for seg in ps.segments:
        head.append(len(pieces))
        pieces.append(seg[: len(seg) - w])
        shifts.append(0.0)
    join = np.zeros(ps.candidates.shape, dtype=np.int64)
    core = np.zeros(ps.candidates.shape, dtype=np.int64)
    for p, seg in enumerate(ps.segments):
        tail = seg[len(seg) - w:]
        for c, (q, o) in enumerate(zip(ps.candidates[p], ps.entry[p], strict=True)):
            nxt = ps.segments[q]
            window = nxt[o: o + w].copy()
            shift = 180.0 * np.round((tail[-1, 0] - window[0, 0]) / 180.0)
            window[:, 0] += shift
            join[p, c] = len(pieces)
            pieces.append(tail * (1 - fade) + window * fade)
            shifts.append(shift)
            core[p, c] = len(pieces)
            pieces.append(nxt[o + w: len(nxt) - w])
            shifts.append(0.0)
    length = np.array([len(x) for x in pieces])
    start = np.concatenate([[0], np.cumsum(length)[:-1]])
    values = np.concatenate(pieces)
    cum = np.concatenate([np.cumsum(x[:, 3:5], axis=0) for x in pieces])  # position after each frame's motion
    total = np.array([x[:, 3:5].sum(axis=0) for x in pieces])
    return _Atlas(values, cum, start, length, total, np.array(shifts), np.array(head), join, core)


def chain(ps: PatternSet, first: np.ndarray, joins: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Draw the chain of every leaf: the pattern after each join, and the pieces end to end.

    Returns
    -------
    order : (L, joins + 1) int, pattern indices
    pieces : (L, 2 * joins + 1) int, piece ids: head, then cross-fade and rest for each join
    """
    atlas = ps.atlas
    n = len(first)
    order = np.empty((n, joins + 1), dtype=np.int64)
    order[:, 0] = first
    pieces = np.empty((n, 2 * joins + 1), dtype=np.int64)
    pieces[:, 0] = atlas.head[first]
    pick = rng.integers(0, ps.candidates.shape[1], size=(n, joins))
    for j in range(joins):
        cur = order[:, j]
        order[:, j + 1] = ps.candidates[cur, pick[:, j]]
        pieces[:, 2 * j + 1] = atlas.join[cur, pick[:, j]]
        pieces[:, 2 * j + 2] = atlas.core[cur, pick[:, j]]
    return order, pieces


def sample_chains(ps: PatternSet, pieces: np.ndarray, tau: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Features and integrated motion of each leaf's chain at fractional capture frames ``tau``.

    Parameters
    ----------
    pieces : (L, K) int, from :func:`chain`
    tau : (L, F) float, capture frames from the start of each chain (clipped to its length)

    Returns
    -------
    values : (L, F, 5) float64, theta (with the joins' shifts), l1, l2, dx, dy
    position : (L, F, 2) float64, the sum of dx, dy up to and including ``tau``, px
    """
    atlas = ps.atlas
    length = atlas.length[pieces]  # (L, K)
    ends = np.cumsum(length, axis=1)
    starts = ends - length
    base = np.cumsum(atlas.total[pieces], axis=1) - atlas.total[pieces]  # (L, K, 2)
    # theta offset of each piece: the shifts of the joins before it (a blend already holds its own)
    shift = np.cumsum(atlas.theta_shift[pieces], axis=1) - atlas.theta_shift[pieces]  # (L, K)
    top = ends[:, -1:].astype(np.float64) - 1.0
    tau = np.clip(tau, 0.0, top)
    lo = np.floor(tau).astype(np.int64)
    frac = tau - lo
    hi = np.minimum(lo + 1, top.astype(np.int64))

    def at(index: np.ndarray):
        k = np.empty(index.shape, dtype=np.int64)
        for i in range(index.shape[0]):  # per leaf: which piece holds each frame
            k[i] = np.searchsorted(ends[i], index[i], side="right")
        rows = np.arange(index.shape[0])[:, None]
        piece = pieces[rows, k]
        local = index - starts[rows, k]
        row = atlas.start[piece] + local
        v = atlas.values[row].copy()
        v[..., 0] += shift[rows, k]
        pos = base[rows, k] + atlas.cum[row]
        return v, pos

    v0, p0 = at(lo)
    v1, p1 = at(hi)
    f = frac[..., None]
    values = v0 * (1 - f) + v1 * f
    # dx[k] = cx[k] - cx[k-1]: the position at frame k includes frame k's own motion
    return values, p0 * (1 - f) + p1 * f


# ---------------------------------------------------------------------------------------------- the scene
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


class Chains(NamedTuple):
    """The chain of patterns each of L leaves plays, and where in it each of F output frames falls."""

    order: np.ndarray  # (L, J + 1) int64, pattern indices, from :func:`chain`
    pieces: np.ndarray  # (L, 2 J + 1) int64, atlas piece ids, from :func:`chain`
    offset: np.ndarray  # (L,) float64, capture frame of the chain at which the leaf appears
    tau: np.ndarray  # (L, F) float64, capture frame of the chain at each output frame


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


def draw_chains(ps: PatternSet, appear: np.ndarray, *, frames: int, per_output: float,
                rng: np.random.Generator) -> Chains:
    """Draw, for every leaf, a chain of patterns long enough for the rest of the shot.

    Each chain is entered at a random frame of its first pattern (mid-pattern, so the leaves do not start in
    step); from the leaf's first frame on, every output frame advances ``per_output`` capture frames.

    Parameters
    ----------
    appear : (L,) int64
        First visible frame of each leaf.
    frames : int
        Output frames F.
    per_output : float
        Capture frames per output frame.
    rng
        Draws, in this order: first pattern, entry frame, the join choices (:func:`chain`).
    """
    n = len(appear)
    needed = (frames - appear) * per_output + 2.0
    first = rng.integers(0, len(ps.segments), size=n)
    offset = rng.uniform(0.0, 1.0, n) * (ps.lengths[first] - ps.blend - 1)  # start mid-pattern
    atlas = ps.atlas
    step_min = int((atlas.length[atlas.join] + atlas.length[atlas.core]).min())  # frames a join adds, at least
    joins = int(np.ceil((needed.max() + offset.max()) / step_min)) + 1
    order, pieces = chain(ps, first, joins, rng)
    f = np.arange(frames)[None, :]
    tau = offset[:, None] + np.maximum(f - appear[:, None], 0) * per_output
    return Chains(order, pieces, offset, tau)


def play_chains(ps: PatternSet, chains: Chains) -> tuple[np.ndarray, np.ndarray]:
    """Features of each leaf's chain at its output frames, and its motion since it appeared.

    Returns
    -------
    values : (L, F, 5) float64
        theta, l1, l2, dx, dy (:func:`sample_chains`).
    moved : (L, F, 2) float64
        Summed dx, dy since the chain's entry frame, capture pixels (image y down).
    """
    values, moved = sample_chains(ps, chains.pieces, chains.tau)
    moved -= sample_chains(ps, chains.pieces, chains.offset[:, None])[1]
    return values, moved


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


#: How the card shows the pattern's angle and size, by ``SceneConfig.mode`` (see "Sides" above).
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


def played_patterns(ps: PatternSet, chains: Chains) -> list[list[str]]:
    """The ids of the patterns each leaf plays in the shot, each once, in the order the leaf first plays it."""
    ends = np.cumsum(ps.atlas.length[chains.pieces], axis=1)
    n, k = chains.pieces.shape
    last = np.array([np.searchsorted(ends[i], chains.tau[i].max(), side="right") for i in range(n)])
    return [list(dict.fromkeys(ps.ids[p] for p in chains.order[i, : min(last[i], k - 1) // 2 + 1]))
            for i in range(n)]


def _checked(patterns: dict, cfg: SceneConfig) -> tuple[float, np.ndarray, np.ndarray]:
    """The scene's pixel size, layer depths and coefficients, once its options are known to make sense."""
    check_memory(cfg.leaves * cfg.frames * BYTES_PER_LEAF_FRAME,
                 f"leaves: {cfg.leaves} leaves over {cfg.frames} frames", parameter="leaves",
                 reduce="use fewer leaves, a shorter duration or a lower fps")
    pixel_size = cfg.pixel_size or patterns.get("pixel_size")
    if not pixel_size:
        raise InputError("pixel_size: the patterns do not say how large a capture pixel is; set pixel_size "
                         "in the scene (metres per capture pixel)")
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
