"""The cast-shadow test: which changed pixels are the wall in the object's shadow, and the shadow's light.

In colour, a region's pixels that are darker than the wall by a common factor in every channel (at most
``SHADOW_DARKEST``, within ``SHADOW_CHROMA`` of each other) are the object's cast shadow (Cucchiara et al.,
IEEE TPAMI 25(10), 2003): a shadow takes light away and keeps the wall's hue and texture, while an object brings
its own colour. Grey footage has only the luminance ratio, so there a shadow is a region darker than the wall by
at most ``SHADOW_DARKEST`` and a dark object is taken for one. A shadow as dark as the object, or an object of
the wall's hue, cannot be told apart in either.

Array functions only: images in, masks and gains out.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..choices import SHADOW_CHROMA

#: The darkest cast shadow taken for one: it keeps 40% of the light (real ones take 15-60% away).
SHADOW_DARKEST = 0.4


def shadow_pixels(image: np.ndarray, background: np.ndarray, changed: np.ndarray, *, grey: bool,
                  sigma: float, chroma: float = SHADOW_CHROMA) -> np.ndarray:
    """The changed pixels that are the wall in a cast shadow.

    A shadow divides the wall's light by a factor common to every channel: the pixel's ratio to the background
    is at least ``SHADOW_DARKEST`` and below 1, and in colour the channels' log-ratios agree within
    ``chroma`` plus 4 σ of their noise. A 3x3 median makes the mask whole: it drops the odd pixel of an
    object's soft edge that is nearly the wall's colour, and fills the odd noisy one of a faint shadow.

    Parameters
    ----------
    image, background : (h, w, 3) float32
    changed : (h, w) bool
        Pixels that differ from the background beyond the noise.
    sigma : float
        Noise of the difference, DN.

    Returns
    -------
    (h, w) bool
    """
    ratio = (image + 0.5) / (background + 0.5)
    mean = ratio.mean(axis=2)
    shadow = changed & (mean >= SHADOW_DARKEST) & (mean < 1.0)
    if not grey:
        log = np.log(np.maximum(ratio, 1e-3))
        spread = log.max(axis=2) - log.min(axis=2)
        shadow &= spread <= chroma + 4.0 * sigma / (background.min(axis=2) + 0.5)
    return cv2.medianBlur(shadow.astype(np.uint8), 3) > 0


def _shadow_gain(img: np.ndarray, bg: np.ndarray, shadow: np.ndarray, *, wall: np.ndarray) -> np.ndarray:
    """Per-pixel, per-channel factor of the wall's light around an object with a cast shadow, (h, w, 3).

    Known on the shadow (its ratio to the background) and on the wall away from the object (1), spread
    over the object and its edge by normalised convolution with a Gaussian of 2 px.
    """
    known = (shadow | wall).astype(np.float32)
    value = np.where(shadow[..., None], (img + 0.5) / (bg + 0.5), 1.0).astype(np.float32)
    num = cv2.GaussianBlur(value * known[..., None], (0, 0), 2.0)
    den = cv2.GaussianBlur(known, (0, 0), 2.0)[..., None]
    gain = np.where(den > 1e-3, num / np.maximum(den, 1e-3), 1.0)
    return np.where(known[..., None] > 0, value, gain).astype(np.float32)
