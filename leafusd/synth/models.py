"""The objects that fall: an outline in unit plate coordinates and a texture mapped onto it (a maple-leaf sprite,
a cherry petal, a card of paper)."""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache
from pathlib import Path

import cv2
import numpy as np

from ..errors import InputError
from ..features import polygon_moments
from ..files import image

SPRITE_DIR = Path(__file__).resolve().parents[1] / "data" / "sprites"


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
    rgba = image.imread(path)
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
