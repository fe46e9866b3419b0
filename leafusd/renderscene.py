"""The renderer-neutral model of an exported file: textured cards under world matrices, seen through a camera.

Every format's reader (see :mod:`leafusd.exchange`) produces a :class:`RenderScene` of plain arrays and the
compositor consumes it, so the file-format layer never depends on the renderer. :class:`SceneBuilder` holds
what the readers share: the texture cache with its flat-colour fallback, a camera's normalised matrix, the
default camera and the "no mesh to draw" error.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError
from .memory import Need, refuse_over_limit

#: The view used for a file without a camera: this vertical field of view, looking along -Z at the cards' bounds.
DEFAULT_FOV = 40.0
#: The aspect of that default view, and of a camera whose file gives none.
DEFAULT_ASPECT = 16 / 9
PROJECTIONS = ("perspective", "orthographic")
#: The longest animation a reader takes: a scene's own longest (an hour at 1000 fps). A file that claims more
#: (an endTimeCode of 1e9) is refused before anything is sampled.
MAX_FRAMES = 3600 * 1000
#: The highest frame (or time-code) rate a reader takes, a scene's own highest (``fps`` in the scene schema).
MAX_FPS = 1000
#: Bytes a card holds per frame: its world matrix (16 float64) and its visibility.
CARD_BYTES_PER_FRAME = 16 * 8 + 1
#: Bytes a card's object holds besides its matrices: the Card, its arrays' headers, its name (700 B measured).
CARD_OBJECT_BYTES = 1024
#: The most cards a file may hold (meshes, PointInstancer instances times their prototype's meshes, glTF mesh
#: nodes), and the most nodes a glTF file may have: 100,000 two-sided leaves. Each card is built in Python (45 us)
#: and each glTF node parsed by pygltflib (1-2 ms), so this bounds the time to read a file as well as its memory.
MAX_CARDS = 200_000
#: The most triangles a file's cards other than quads may hold, all together (an instance's count as often as it
#: is drawn): the compositor warps a quad whole but draws every other face triangle by triangle, in Python, every
#: frame.
MAX_TRIANGLES = 100_000
#: How a material that blends (glTF BLEND, USD opacity without a threshold) is drawn: as a cut-out at this alpha.
BLEND_CUTOFF = 0.5


@dataclass
class Card:
    """One textured mesh of a file.

    points : (n, 3) float64, local vertices
    uv : (n, 2) float64, texture coordinates in image space (0, 0 top left, 1, 1 bottom right)
    faces : (t, 3) int, triangles (a quad is two, 0-1-2 and 0-2-3, with its corners in order)
    texture : (h, w, 4) uint8 RGBA, sRGB
    cutoff : alpha cutoff in [0, 1] for cut-outs, or None for opaque
    world : (F, 4, 4) float64 world matrices (column vectors) at each output frame
    visible : (F,) bool
    """

    name: str
    points: np.ndarray
    uv: np.ndarray
    faces: np.ndarray
    texture: np.ndarray
    cutoff: float | None
    world: np.ndarray
    visible: np.ndarray
    quad: bool = field(init=False)

    def __post_init__(self):
        # a quad with its corners in order is warped with one homography
        self.quad = len(self.points) == 4 and np.array_equal(self.faces, [[0, 1, 2], [0, 2, 3]])


@dataclass
class Camera:
    """world : (4, 4) float64, camera to world (looking along its -Z, up +Y); fov : vertical, degrees.

    An orthographic camera (``projection = "orthographic"``) frames ``half_height`` metres above and below its axis
    at every depth, and ``aspect`` times that across; its ``fov`` is not used.
    """

    world: np.ndarray
    fov: float
    aspect: float
    near: float = 0.01
    default: bool = False
    projection: str = "perspective"
    half_height: float | None = None

    def __post_init__(self):
        if self.projection not in PROJECTIONS:
            raise ValueError(f"projection must be one of {PROJECTIONS}, not {self.projection!r}")
        if self.projection == "orthographic" and not (self.half_height and self.half_height > 0):
            raise ValueError("an orthographic camera needs its half_height > 0")


@dataclass
class RenderScene:
    name: str
    fps: float
    frames: int
    cards: list[Card]
    camera: Camera
    source: str = ""


def default_camera(cards: list[Card], aspect: float = DEFAULT_ASPECT) -> Camera:
    """A camera for a file that has none: looking along -Z at the cards' bounds at frame 0, framing them."""
    corners = [(c.world[0] @ np.c_[c.points, np.ones(len(c.points))].T).T[:, :3] for c in cards if c.visible[0]]
    if not corners:
        corners = [(c.world[0] @ np.c_[c.points, np.ones(len(c.points))].T).T[:, :3] for c in cards]
    pts = np.concatenate(corners)
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    centre = (lo + hi) / 2
    half = max((hi[1] - lo[1]) / 2, (hi[0] - lo[0]) / 2 / aspect, 1e-3) * 1.1
    distance = half / np.tan(np.radians(DEFAULT_FOV) / 2)
    world = np.eye(4)
    world[:3, 3] = [centre[0], centre[1], hi[2] + distance]
    return Camera(world=world, fov=DEFAULT_FOV, aspect=aspect, default=True)


def camera_at(world: np.ndarray, *, fov: float, aspect: float, near: float, projection: str = "perspective",
              half_height: float | None = None) -> Camera:
    """A camera at a (4, 4) column-vector world matrix; its scale is taken out, since a camera's scale does not
    zoom."""
    m = np.array(world, dtype=np.float64)
    m[:3, :3] /= np.linalg.norm(m[:3, :3], axis=0)
    return Camera(world=m, fov=float(fov), aspect=float(aspect), near=float(near), projection=projection,
                  half_height=None if half_height is None else float(half_height))


def flat_texture(colour: tuple[float, ...] | None = None) -> np.ndarray:
    """A 1 x 1 RGBA texture of a linear-ish [0, 1] RGB colour (white when None): (1, 1, 4) uint8."""
    rgb = np.clip(np.array(colour or (1.0, 1.0, 1.0), dtype=np.float64)[:3] * 255, 0, 255).astype(np.uint8)
    return np.concatenate([rgb, [255]]).astype(np.uint8).reshape(1, 1, 4)


class SceneBuilder:
    """What a reader collects while it walks a file: the cards, each texture decoded once, and the camera.

    ``finish`` checks that there is something to draw and falls back to :func:`default_camera`.
    """

    def __init__(self, path: str | Path, *, kind: str):
        self.path = Path(path)
        self.kind = kind  # "stage", "glTF file": how the error messages name the file
        self.cards: list[Card] = []
        self.camera: Camera | None = None
        self._textures: dict[object, np.ndarray] = {}
        self.triangles = 0  # of the cards so far (see add_triangles)

    def check_frames(self, frames: int) -> int:
        """``frames``, refused when the file claims an animation longer than ``MAX_FRAMES``."""
        if not 1 <= frames <= MAX_FRAMES:
            raise InputError(f"{self.path}: the {self.kind} claims {frames} frames; leafusd reads 1 to {MAX_FRAMES}")
        return frames

    def refuse_oversized_matrices(self, frames: int, *, cards: int, per_card: int = CARD_BYTES_PER_FRAME,
                                  per_frame: int = 0) -> None:
        """Refuse, with the figure, a file whose ``cards`` (at most ``MAX_CARDS``) with their matrices over
        ``frames`` (``per_card`` bytes a card and frame, and ``per_frame`` bytes a frame that the reader holds
        besides) would pass the memory limit."""
        if cards > MAX_CARDS:
            raise InputError(f"{self.path}: the {self.kind} holds {cards:,} cards; leafusd reads at most "
                             f"{MAX_CARDS:,} (each is built and drawn one by one)")
        what = f"{self.path}: {f'{cards:,} cards over ' if cards else ''}{frames:,} frames"
        refuse_over_limit([Need(what, frames * (cards * per_card + per_frame) + cards * CARD_OBJECT_BYTES)],
                          what=what, remedy=("the file asks for more than leafusd reads", None))

    def add_triangles(self, count: int, *, where: str) -> None:
        """Count ``count`` more triangles to draw (``where`` names them), refused past ``MAX_TRIANGLES`` in all,
        before the faces are read."""
        self.triangles += count
        if self.triangles > MAX_TRIANGLES:
            raise InputError(f"{where}: the {self.kind}'s cards hold {self.triangles:,} triangles so far; leafusd "
                             f"draws at most {MAX_TRIANGLES:,} (triangle by triangle, every frame)")

    def texture(self, key: object, load: Callable[[], np.ndarray]) -> np.ndarray:
        """The texture known by ``key`` (a resolved path, an image index), loaded on first use."""
        if key not in self._textures:
            self._textures[key] = load()
        return self._textures[key]

    def finish(self, *, name: str, fps: float, frames: int) -> RenderScene:
        if not self.cards:
            raise InputError(f"{self.path}: the {self.kind} has no mesh to draw")
        camera = self.camera if self.camera is not None else default_camera(self.cards)
        return RenderScene(name=name, fps=fps, frames=frames, cards=self.cards, camera=camera,
                           source=str(self.path))
