"""The scene's data model: the config a scene file gives (:class:`SceneConfig`, its :class:`Species` and
:class:`LayerSpacing`), the per-leaf :class:`Tracks` that :func:`leafusd.scene.build_tracks` makes, and the card
every leaf is drawn on. What the writers (USD, glTF) and the scene-file reader need, and nothing that builds tracks.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np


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

