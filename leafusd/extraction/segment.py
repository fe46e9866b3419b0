"""Segmentation: the moving regions of a frame against its background, their shadows taken out, and the
object's soft coverage.

The moving regions are ``gray(|frame - B_f|)`` above ``NOISE_SIGMAS`` times the robust noise of that
difference; a region's cast shadow (:mod:`.shadow`) is taken out of it.

``D = gray(|frame - B_f|)`` is linear in the object's coverage of a pixel, so a soft coverage
``alpha = (D - d0) / (M - d0)`` follows (:meth:`Segmenter.coverage`), with ``d0`` the noise floor and ``M`` the
object's contrast nearby. Where a shadow touches the object, ``B_f`` is darkened there by the shadow's own
ratio, so the object's edge is measured against the shadowed wall.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from ..choices import SHADOW_CHROMA
from .background import GREY_CONVERSION
from .camera import is_grey, noise_floor
from .shadow import LUMA, _shadow_gain, edge_pieces, shadow_pixels, texture_cue, unjudged_pieces, wall_seen

#: A moving region is this many noise sigmas (of the signed grey difference) above the floor: a false pixel
#: in 3 million.
NOISE_SIGMAS = 5.0


# ---------------------------------------------------------------------------------------------- regions
@dataclass
class Region:
    """One moving region of a frame: the object, a hand, a second leaf... with its cast shadow, if any."""

    contour: np.ndarray  # (k, 1, 2) int32, frame pixel coordinates
    area: float  # px
    centre: np.ndarray  # (2,) float64, centroid of the filled contour
    contrast: np.ndarray  # (3,) float64: mean colour less the wall's, over the region
    touches: bool  # the frame's, ROI's or mask's border
    shadow: np.ndarray | None = None  # (h, w) bool over ``shadow_box``: the suppressed cast shadow
    shadow_box: tuple[int, int, int, int] = (0, 0, 0, 0)  # x0, y0, x1, y1
    shadow_like: bool = False  # all of it passed the shadow's ratio test, and nothing else told (grey footage)

    def shadow_over(self, box: tuple[int, int, int, int]) -> np.ndarray:
        """The region's shadow, (y1 - y0, x1 - x0) bool over ``box`` = (x0, y0, x1, y1) (False outside the box it
        was found in, and all False when it has none)."""
        x0, y0, x1, y1 = box
        out = np.zeros((y1 - y0, x1 - x0), bool)
        if self.shadow is None:
            return out
        sx0, sy0, sx1, sy1 = self.shadow_box
        ax0, ay0, ax1, ay1 = max(x0, sx0), max(y0, sy0), min(x1, sx1), min(y1, sy1)
        if ax1 > ax0 and ay1 > ay0:
            out[ay0 - y0:ay1 - y0, ax0 - x0:ax1 - x0] = self.shadow[ay0 - sy0:ay1 - sy0, ax0 - sx0:ax1 - sx0]
        return out


class Segmenter:
    """Per-frame segmentation against a background.

    Parameters
    ----------
    background : (h, w, 3) uint8
    sample_frame : (h, w, 3) uint8
        A frame of the clip, for the noise floor of the difference (lit as ``background``).
    min_area : int
        Regions smaller than this (px) are noise.
    order : "rgb" or "bgr"
        Channel order of the frames and background (the features do not depend on it).
    valid : (h, w) uint8, optional
        Nonzero where the frame shows the wall (``--mask``); the object must not touch the rest.
    grey : bool, optional
        Whether the camera is monochrome (its shadow test has the luminance alone); default: ``is_grey`` of
        the sample frame.
    shadow_chroma : float
        How far a shadow's ratio to the wall may differ between channels, log units (:func:`shadow_pixels`).
    """

    def __init__(self, background: np.ndarray, sample_frame: np.ndarray, *, min_area: int = 40,
                 order: str = "rgb", valid: np.ndarray | None = None, grey: bool | None = None,
                 shadow_chroma: float = SHADOW_CHROMA):
        self._gray = GREY_CONVERSION[order]
        self.min_area = min_area
        self.h, self.w = background.shape[:2]
        self.valid = valid
        self._invalid = None if valid is None else (valid == 0)
        self.grey = is_grey(sample_frame) if grey is None else grey
        self.shadow_chroma = shadow_chroma
        self._weights = LUMA if order == "rgb" else LUMA[::-1]
        self.d0, self.sigma = self.noise(sample_frame, background)
        self.threshold = self.d0 + NOISE_SIGMAS * self.sigma + 3.0
        self._square3 = cv2.getStructuringElement(cv2.MORPH_RECT, (3, 3))

    def noise(self, frame: np.ndarray, background: np.ndarray) -> tuple[float, float]:
        """Floor and sigma of ``frame``'s difference from ``background`` (:func:`noise_floor`)."""
        signed = self.grey_of(frame.astype(np.float32) - background.astype(np.float32))
        return noise_floor(self.difference(frame, background), signed, self.valid)

    def _texture(self, image: np.ndarray, background: np.ndarray, changed: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray]:
        return texture_cue(image, background, sigma=self.sigma, weights=self._weights, changed=changed)

    def _shadow(self, image: np.ndarray, background: np.ndarray, changed: np.ndarray,
                texture: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        return shadow_pixels(image, background, changed, grey=self.grey, sigma=self.sigma, chroma=self.shadow_chroma,
                             texture=self._texture(image, background, changed) if texture is None else texture,
                             weights=self._weights)

    def grey_of(self, image: np.ndarray) -> np.ndarray:
        """Grey of a float image ((..., 3) float32 -> (...) float32), its channels summed in R, G, B order
        whatever their layout, so that both layouts give the same bits."""
        r, b = (0, 2) if self._gray == cv2.COLOR_RGB2GRAY else (2, 0)
        return 0.299 * image[..., r] + 0.587 * image[..., 1] + 0.114 * image[..., b]

    def excess(self, image: np.ndarray, background: np.ndarray) -> np.ndarray:
        """``gray(|image - background|)`` less the noise floor ``d0``, of float crops ((h, w, 3) float32 each):
        (h, w) float32, the object's contrast at each pixel (below 0 in the noise)."""
        return self.grey_of(cv2.absdiff(image, background)) - self.d0

    def difference(self, frame: np.ndarray, background: np.ndarray) -> np.ndarray:
        """``gray(|frame - background|)``, (h, w) uint8: linear in the object's coverage of each pixel."""
        d = cv2.cvtColor(cv2.absdiff(frame, background), self._gray)
        if self.valid is not None:
            d = cv2.bitwise_and(d, self.valid)
        return d

    def regions(self, frame: np.ndarray, background: np.ndarray, *, shadows: list[np.ndarray] | None = None
                ) -> list[Region]:
        """The moving regions of ``frame`` of at least ``min_area`` px, each with its shadow taken out.

        ``shadows``, when given, gets the contours ((k, 1, 2) int32, frame coordinates) of the regions that were
        all cast shadow and so are not among those returned: a frame where they are all that moves shows the
        object's shadow without the object."""
        binary = cv2.threshold(self.difference(frame, background), self.threshold, 255, cv2.THRESH_BINARY)[1]
        grown = cv2.dilate(binary, self._square3)  # joins fragments a pixel or two apart
        # External contours are the regions with their holes filled; on a sparse mask they are ~30x cheaper to
        # find than labelled connected components.
        contours = cv2.findContours(grown, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
        out = []
        for c in contours:
            if _pixel_area(c) < self.min_area:
                continue
            x, y, w, h = cv2.boundingRect(c)
            x0, y0, x1, y1 = max(x - 4, 0), max(y - 4, 0), min(x + w + 4, self.w), min(y + h + 4, self.h)
            img = frame[y0:y1, x0:x1].astype(np.float32)
            bg = background[y0:y1, x0:x1].astype(np.float32)
            inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.drawContours(inside, [c - [x0, y0]], -1, 1, thickness=cv2.FILLED)
            moving = (binary[y0:y1, x0:x1] > 0) & (inside > 0)
            changed = (inside > 0) & (self.grey_of(cv2.absdiff(img, bg)) > self.d0 + 3.0 * self.sigma)
            texture = self._texture(img, bg, changed)
            shadow = self._shadow(img, bg, changed, texture) & moving
            judged = moving & texture[0] & ~texture[1]
            ratio = self.grey_of(img) / (self.grey_of(bg) + 0.5)
            shadow = unjudged_pieces(shadow, judged, ratio, texture=texture)
            if np.count_nonzero(shadow) < self.min_area:
                out.append(self._region(c, img, bg, (x0, y0, x1, y1), None))
                continue
            # what is left of the region without its shadow, less the shadow's thin rims
            rest = cv2.morphologyEx((moving & ~shadow).astype(np.uint8), cv2.MORPH_OPEN, self._square3)
            confirmed = shadow & texture[1]  # what a cue says is the wall under a shadow
            if rest.any() and self.grey:
                # a piece as sharp against the wall as the object is the object; one softer is a shadow (in grey,
                # where nothing else tells: in colour the hue has said it)
                sharp, soft = edge_pieces(shadow & ~confirmed, rest > 0, binary[y0:y1, x0:x1] == 0, ratio)
                confirmed |= soft
                if sharp.any():
                    shadow &= ~sharp
                    rest = cv2.morphologyEx((moving & ~shadow).astype(np.uint8), cv2.MORPH_OPEN, self._square3)
            rest = cv2.dilate(rest, self._square3)
            pieces = cv2.findContours(rest, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
            parts = [p for p in pieces if _pixel_area(p) >= self.min_area]
            # in grey, shadow-like pixels that no cue judged and that outnumber the rest: the ratio alone says no
            # more of them than of a region with nothing else (the rest, the darkest bits of a dark object)
            unjudged = self.grey and bool(parts) and \
                np.count_nonzero(shadow & ~confirmed) > sum(_pixel_area(p) for p in parts)
            if not parts or (unjudged and not wall_seen(shadow, texture, min_area=self.min_area)):
                # nothing but pixels a shadow could be: a shadow only when the wall's texture is seen through it or,
                # in colour, its hue is the wall's; in grey the ratio alone is not enough, and a dark object stays
                if self.grey and not wall_seen(shadow, texture, min_area=self.min_area):
                    out.append(self._region(c, img, bg, (x0, y0, x1, y1), None))
                    out[-1].shadow_like = True  # a shadow only at a steady offset from an object (steady_shadows)
                elif shadows is not None:
                    shadows.append(c)
                continue
            # an object's smaller pieces (a tip cut off by a stripe or a blotch) count for its hull once a piece is
            # an object, where they are brighter than the wall beyond the noise (they are moving), which no shadow
            # is: an edge-on tip's lit stripes, a pixel or two wide and under min_area, that the opening took.
            # (Small pieces that are merely not shadow-like may be a textured shadow's misjudged windows.) In
            # colour, what passed the hue test beside the pieces is their shadow; in grey, a blotch may have cut a
            # piece's thin rim open, and what the cues did not confirm within the hull is the object
            bright = (moving & (ratio > 1.0)).astype(np.uint8)
            small = [] if not bright.any() else list(cv2.findContours(
                cv2.dilate(bright, self._square3), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0])
            if len(parts) == 1 and not small and not self.grey:
                whole = parts[0]
            else:
                whole = one_object(parts + small, moving, confirmed if self.grey else shadow)
            out.append(self._region(whole + [x0, y0], img, bg, (x0, y0, x1, y1), shadow))
        return out

    def _region(self, contour: np.ndarray, img: np.ndarray, bg: np.ndarray, box: tuple[int, int, int, int],
                shadow: np.ndarray | None) -> Region:
        x0, y0, x1, y1 = box
        filled = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(filled, [contour - [x0, y0]], -1, 1, thickness=cv2.FILLED)
        m = cv2.moments(filled, binaryImage=True)
        centre = np.array([m["m10"] / m["m00"] + x0 + 0.5, m["m01"] / m["m00"] + y0 + 0.5])
        contrast = (np.array(cv2.mean(img, filled)[:3]) - np.array(cv2.mean(bg, filled)[:3]))
        x, y, w, h = cv2.boundingRect(contour)
        touches = x <= 0 or y <= 0 or x + w >= self.w or y + h >= self.h
        if not touches and self._invalid is not None:
            near = cv2.dilate(filled, self._square3) > 0
            touches = bool(np.any(self._invalid[y0:y1, x0:x1] & near))
        if shadow is not None:
            shadow = shadow & (filled == 0)
            if np.count_nonzero(shadow) < self.min_area:
                # what is left outside the object is as small as noise (the rims of its own dark stripes): no
                # shadow, so that coverage does not measure the object against a wall darkened to their level
                shadow = None
        return Region(contour, _pixel_area(contour), centre, contrast, touches, shadow, box)

    def coverage(self, frame: np.ndarray, background: np.ndarray, region: Region, *, smear: float = 0.0
                 ) -> tuple[np.ndarray, tuple[int, int]]:
        """The object's soft coverage around ``region``: a (h, w) float64 crop and its (x, y) origin.

        The object's contrast at a pixel is the largest difference within 3 px plus ``smear`` (the motion blur's
        length, px), so that it reaches past a smeared edge onto the object itself.

        Where the region's shadow touches it, the background is darkened by the shadow's own ratio to the wall
        (spread over the object by normalised convolution), so the edge is measured against the shadowed wall.
        """
        x, y, w, h = cv2.boundingRect(region.contour)
        m = 8 + int(np.ceil(smear))  # room for the soft edge, and for faint parts beyond the threshold
        x0, y0, x1, y1 = max(x - m, 0), max(y - m, 0), min(x + w + m, self.w), min(y + h + m, self.h)
        filled = np.zeros((y1 - y0, x1 - x0), np.uint8)
        cv2.drawContours(filled, [region.contour - [x0, y0]], -1, 1, thickness=cv2.FILLED)
        band = cv2.dilate(filled, self._square3, iterations=2)
        img = frame[y0:y1, x0:x1].astype(np.float32)
        bg = background[y0:y1, x0:x1].astype(np.float32)
        shadow = None
        own = None if region.shadow is None else region.shadow_over((x0, y0, x1, y1))
        if own is not None and own.any():
            # every shadowed pixel around the object, its soft rim too, not only the region's own
            changed = self.grey_of(cv2.absdiff(img, bg)) > self.d0 + 3.0 * self.sigma
            shadow = self._shadow(img, bg, changed) & (filled == 0) | own
            bg = bg * _shadow_gain(img, bg, shadow, wall=(band == 0))
        d = self.excess(img, bg)
        if shadow is not None:
            # against the shadowed wall, the region's shadowed pixels that the ratio test missed are no longer
            # the object: only the outline of what still differs is
            still = ((d > self.threshold - self.d0) & (filled > 0)).astype(np.uint8)
            parts = cv2.findContours(cv2.dilate(still, self._square3), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
            filled = np.zeros_like(filled)
            if parts:
                cv2.drawContours(filled, [max(parts, key=cv2.contourArea)], -1, 1, thickness=cv2.FILLED)
        reach = 7 + 2 * int(np.ceil(smear))
        square = np.ones((reach, reach), np.uint8)
        if shadow is None:
            nearby = cv2.dilate(cv2.blur(d, (3, 3)), square)
        else:
            nearby = self._own_contrast(img, bg, filled > 0, square)
        contrast = np.maximum(nearby, self.threshold - self.d0)
        coverage = np.clip(d / contrast, 0.0, 1.0)
        # hysteresis: what joins the region with a quarter of the object's contrast (and beyond the noise) is
        # the object too: a thin tip, smeared by the motion, falls under the threshold in places, and a quarter
        # is half of its half-coverage level; a shadow's rim and a codec's ringing around the object are not
        faint = ((d > 3.0 * self.sigma) & (coverage >= 0.25)) | (filled > 0)
        if shadow is not None:
            faint &= ~shadow | (filled > 0)
        faint = faint.astype(np.uint8)
        n, labels = cv2.connectedComponents(faint, connectivity=8)
        if n > 2:
            joined = np.zeros(n, bool)
            joined[np.unique(labels[filled > 0])] = True
            joined[0] = False
            support = joined[labels].astype(np.uint8)
        else:
            support = faint
        band = cv2.dilate(support, self._square3, iterations=2)
        core = cv2.erode(filled, self._square3, iterations=3)
        alpha = coverage.astype(np.float64)
        alpha[core > 0] = 1.0
        alpha[band == 0] = 0.0
        if shadow is not None:
            alpha[shadow & (filled == 0)] = 0.0
        if self._invalid is not None:
            alpha[self._invalid[y0:y1, x0:x1]] = 0.0
        return alpha, (x0, y0)

    def _own_contrast(self, img: np.ndarray, bg: np.ndarray, inside: np.ndarray, square: np.ndarray) -> np.ndarray:
        """The object's contrast at each pixel against that pixel's own (shadowed) wall: the largest difference of
        the object's colours within ``square`` (its pixels ``inside``, 3x3-smoothed against the noise) from
        ``bg`` there, per channel, in grey less the floor, (h, w) float32.

        Where the wall's light changes across the object (its shadow on one side), the object's interior is
        measured against a wall brighter or darker than its edge's: the largest difference nearby (as without a
        shadow) would take the contrast from the wrong wall, and the shadow side's edge would read thin.
        """
        smooth = cv2.blur(img, (3, 3))
        far = np.float32(1e6)
        hi = cv2.dilate(np.where(inside[..., None], smooth, -far).astype(np.float32), square)
        lo = cv2.erode(np.where(inside[..., None], smooth, far).astype(np.float32), square)
        return self.grey_of(np.maximum(np.maximum(hi - bg, bg - lo), 0.0)) - self.d0


def _pixel_area(contour: np.ndarray) -> float:
    """Pixels in the region a pixel-centre contour encloses (its polygon area plus the half-pixel rim)."""
    return cv2.contourArea(contour) + 0.5 * cv2.arcLength(contour, True) + 1.0


def one_object(parts: list[np.ndarray], moving: np.ndarray, wall: np.ndarray) -> np.ndarray:
    """One outline for the pieces of one moving region left once its shadow-like pixels are out.

    An object's own dark veins, stripes or blotches pass the shadow's ratio test where the wall has no texture
    to tell them by, and cut it into pieces. What joins the pieces within their convex hull is the object: a
    shadow lies beside it, outside the hull of its lit parts. Only what a cue says is the wall under a shadow
    (``wall``: its texture seen through, or a penumbra's gradual edge, :func:`.shadow.edge_pieces`) is kept out.
    A single piece is treated alike: a blotch that cuts its thin rim open is within its hull.

    Parameters
    ----------
    parts : list of (k, 1, 2) int32 contours, crop coordinates
    moving, wall : (h, w) bool
        The region's pixels beyond the noise; those that a cue says are the wall under a shadow.

    Returns
    -------
    (k, 1, 2) int32 contour, crop coordinates
    """
    mask = np.zeros(moving.shape, np.uint8)
    cv2.drawContours(mask, parts, -1, 1, thickness=cv2.FILLED)
    hull = np.zeros_like(mask)
    cv2.fillConvexPoly(hull, cv2.convexHull(np.concatenate(parts)), 1)
    mask |= (moving & ~wall & (hull > 0)).astype(np.uint8)
    outlines = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
    if len(outlines) > 1:  # the hull's moving pixels did not join them (a wall-coloured band between): the hull
        outlines = cv2.findContours(hull, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0]
    return max(outlines, key=cv2.contourArea)


def steady_shadows(candidates: list[list[Region]]) -> list[list[Region]]:
    """The clip's regions less the shadow-like ones that keep a steady offset from the object.

    A shadow cast on the wall lies at the object's distance from the wall times the tangent of the light's
    angle: the same offset all through a fall. A shadow-like region (:attr:`Region.shadow_like`) is taken for
    the shadow in the frames with one other region, where its offset from that one is within half the object's
    size (what the object hiding part of it can move its centroid) of the clip's median offset; a dark object
    moves on its own, and one alone in the picture is never taken out.
    """
    pairs = []
    for regions in candidates:
        others = [r for r in regions if not r.shadow_like]
        if len(others) == 1:
            pairs += [(r, r.centre - others[0].centre, np.sqrt(others[0].area)) for r in regions if r.shadow_like]
    if not pairs:
        return candidates
    middle = np.median([off for _, off, _ in pairs], axis=0)
    drop = {id(r) for r, off, size in pairs if np.linalg.norm(off - middle) <= 0.5 * size}
    return [[r for r in regions if id(r) not in drop] for regions in candidates]


def _canvas(pieces: list[Region], margin: int) -> tuple[list[np.ndarray], tuple[int, int], tuple[int, int]]:
    """Each piece filled on a canvas that holds them all with ``margin`` px around: the masks, the canvas's
    (x, y) origin and its (w, h)."""
    pts = np.concatenate([p.contour for p in pieces]).reshape(-1, 2)
    x0, y0 = (int(v) for v in pts.min(axis=0) - margin)
    w, h = (int(v) for v in pts.max(axis=0) - (x0, y0) + margin + 1)
    masks = []
    for p in pieces:
        m = np.zeros((h, w), np.uint8)
        cv2.drawContours(m, [p.contour - [x0, y0]], -1, 1, thickness=cv2.FILLED)
        masks.append(m)
    return masks, (x0, y0), (w, h)


def piece_gap(a: Region, b: Region) -> float:
    """The gap between two regions, px: the least distance from a pixel of one to a pixel of the other, less 1
    (0 when they touch)."""
    (ma, mb), _, _ = _canvas([a, b], 2)
    if np.any(ma & mb):
        return 0.0
    dist = cv2.distanceTransform((mb == 0).astype(np.uint8), cv2.DIST_L2, 5)
    return max(float(dist[ma > 0].min()) - 1.0, 0.0)


def join_pieces(pieces: list[Region]) -> Region:
    """One region for the pieces of one object: their outlines filled and closed across the gaps between them.

    The closing's disc spans the widest gap between a piece and its nearest other (:func:`piece_gap`), plus the
    3x3 that joins fragments in :meth:`Segmenter.regions`: what the object hid by matching the wall there is
    inside the outline, as it is inside the outline of a region with a hole. Its area is the outline's, its
    contrast the pieces' area-weighted mean; it touches the border when a piece does, and keeps the largest
    piece's shadow.
    """
    if len(pieces) == 1:
        return pieces[0]
    gap = max(min(piece_gap(p, q) for q in pieces if q is not p) for p in pieces)
    k = 2 * int(np.ceil(gap / 2.0)) + 3
    masks, (x0, y0), _ = _canvas(pieces, k + 1)
    mask = np.bitwise_or.reduce(masks)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    outline = max(cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_SIMPLE)[0], key=cv2.contourArea)
    filled = np.zeros_like(mask)
    cv2.drawContours(filled, [outline], -1, 1, thickness=cv2.FILLED)
    m = cv2.moments(filled, binaryImage=True)
    centre = np.array([m["m10"] / m["m00"] + x0 + 0.5, m["m01"] / m["m00"] + y0 + 0.5])
    areas = np.array([p.area for p in pieces])
    contrast = (np.array([p.contrast for p in pieces]) * areas[:, None]).sum(axis=0) / areas.sum()
    big = pieces[int(np.argmax(areas))]
    return Region(outline + [x0, y0], _pixel_area(outline), centre, contrast, any(p.touches for p in pieces),
                  big.shadow, big.shadow_box, all(p.shadow_like for p in pieces))
