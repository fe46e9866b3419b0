"""Sprite maths on RGBA arrays: the lower side of a leaf, the principal-axis aspect of a cut-out."""

from __future__ import annotations

import cv2
import numpy as np


def derive_back(rgba: np.ndarray, *, pale: float = 0.35, saturation: float = 0.55) -> np.ndarray:
    """The lower side of a leaf from a scan of its upper side.

    Mirrored left to right (the same outline seen from behind), less saturated and paler, as the underside of
    most leaves is. Alpha is mirrored unchanged.

    Parameters
    ----------
    rgba : (h, w, 4) uint8
    pale : float, how far colours move towards white (0 none, 1 white)
    saturation : float, saturation kept (1 unchanged)

    Returns
    -------
    (h, w, 4) uint8
    """
    flipped = np.ascontiguousarray(rgba[:, ::-1])
    rgb = flipped[..., :3].astype(np.float32) / 255.0
    hsv = cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)
    hsv[..., 1] *= saturation
    rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)
    rgb = rgb + (1.0 - rgb) * pale
    out = flipped.copy()
    out[..., :3] = np.clip(rgb * 255.0 + 0.5, 0, 255).astype(np.uint8)
    return out


def aspect(rgba: np.ndarray) -> float:
    """Width over length of a sprite image, the length being its longer side (<= 1).

    Cards map the whole image (its transparent margin too), so this is the card's aspect.
    """
    h, w = rgba.shape[:2]
    return min(w, h) / max(w, h)


def lengthwise(rgba: np.ndarray) -> np.ndarray:
    """The sprite turned so that its longer side runs along the image's width (u), top to the right.

    A card's length is its local X, along which its texture's u runs; the shipped leaf scans stand upright,
    tip up, so they turn a quarter clockwise and the tip points along +X.
    """
    h, w = rgba.shape[:2]
    return np.ascontiguousarray(np.rot90(rgba, k=-1)) if h > w else rgba


def bleed(rgba: np.ndarray, *, cutoff: int = 128) -> np.ndarray:
    """The sprite with the colour of every texel below ``cutoff`` alpha replaced by that of the nearest texel at
    or above it ("alpha bleeding"). A renderer filtering the texture bilinearly at a cut-out's edge then mixes in
    the leaf's own colour, not whatever the scan held around it; the flat colours also compress better. Alpha
    is unchanged. (h, w, 4) uint8 -> (h, w, 4) uint8
    """
    solid = rgba[..., 3] >= cutoff
    if solid.all() or not solid.any():
        return rgba.copy()
    _, labels = cv2.distanceTransformWithLabels((~solid).astype(np.uint8), cv2.DIST_L2, 5,
                                                labelType=cv2.DIST_LABEL_PIXEL)
    colour = np.zeros((labels.max() + 1, 3), np.uint8)
    colour[labels[solid]] = rgba[solid][:, :3]
    out = rgba.copy()
    out[~solid, :3] = colour[labels[~solid]]
    return out

