"""The reference software compositor: textured cards under an animated hierarchy, seen through a camera.

It draws what an exported *file* says, not the in-memory scene: each format's reader (:mod:`leafusd.exchange`)
turns a file into a :class:`~leafusd.renderscene.RenderScene` of plain arrays, and this module projects and
composites it. So a bug in a writer shows up in the renders.

Drawing rules
-------------
- Each card's corners go through its world matrix and the camera (a pinhole with the file's vertical field of
  view and aspect, or an orthographic camera with its height; pixel centres at half-integers). A card with any
  corner behind the near plane (cards are not clipped), or seen from its back (its faces are single-sided), is
  skipped, and so is a card whose world matrix has collapsed (a zero scale hides).
- Quads are warped from the texture with a homography (exact perspective), other faces triangle by triangle with
  an affine warp; the texture is sampled bilinearly at each pixel centre, with no mip levels. (Averaging the alpha
  of minified textures before the cut-out test, as mip levels do, shrinks thin leaves; one sample a pixel agrees
  with Blender's Cycles to an IoU of 0.999 on the sample scene.)
- The alpha rule is the material's: a cut-out shows where the filtered alpha is at least its cutoff (glTF MASK's
  ``alphaCutoff``, USD's ``opacityThreshold``); an opaque card shows everywhere inside its outline.
- Cards are drawn from far to near (by the depth of their centre) over the background, with no blending: every
  pixel is one texel colour. Colours stay in the textures' sRGB encoding throughout: the compositor is
  consistently sRGB, which MASK cut-outs (no partial coverage) make exact.
"""

from __future__ import annotations

import cv2
import numpy as np

from .errors import InputError
from .renderscene import CARD_BYTES_PER_FRAME, Camera, Card, RenderScene, default_camera

__all__ = ["Camera", "Card", "Compositor", "RenderScene", "cover", "default_camera", "psnr"]


#: Where an opaque card's outline is drawn: at half coverage of its edge texels by the warp's empty border.
OPAQUE_EDGE = 0.5
#: The warp cache (a card that has not moved since the frame before reuses its warp) holds at most this many bytes
#: a frame pixel: one warp that fills the frame (RGB and mask). What it saves is the plate card, which fills the
#: frame and does not move (without a cache the street draws 3x slower); past the budget a card is warped again
#: each frame, which draws the same. The street at 1280x720 runs as fast with 4 as with 8 (its 4.6 in all).
CACHE_BYTES_PER_PIXEL = 4
#: What drawing a frame holds at its peak besides the cache, bytes a frame pixel: the frame (3) and the warp of a
#: card that fills it (RGBA 4, its RGB 3 and mask 1). With the cache, :func:`drawing_memory` of a process.
FRAME_BYTES_PER_PIXEL = 3 + 8


class Compositor:
    """Renders frames of a :class:`RenderScene` at ``size`` (width, height), optionally over a background image
    that fills the frame (behind every card)."""

    def __init__(self, scene: RenderScene, size: tuple[int, int], *, background: np.ndarray | None = None):
        self.scene = scene
        self.width, self.height = size
        if self.width < 2 or self.height < 2:
            raise InputError(f"size {self.width}x{self.height}: too small to draw (at least 2x2 px)", parameter="size")
        cam = scene.camera
        self.view = np.linalg.inv(cam.world)
        # the vertical field of view (or an orthographic camera's height) spans the frame's height; pixels are
        # square, so a frame wider than the camera's aspect shows more at the sides
        self.orthographic = cam.projection == "orthographic"
        self.focal = (self.height / 2) / (cam.half_height if self.orthographic else np.tan(np.radians(cam.fov) / 2))
        self.backdrop = np.zeros((self.height, self.width, 3), np.uint8)
        if background is not None:
            self.backdrop = cover(background, self.width, self.height)
        # per card: texture as RGBA with the alpha that the rule tests (opaque cards: all 255), uv in pixels; the
        # opaque copy of a texture is made once, however many cards share it
        self._textures = []
        opaque: dict[int, np.ndarray] = {}
        for c in scene.cards:
            tex = np.ascontiguousarray(c.texture)
            if c.cutoff is None:
                if id(c.texture) not in opaque:
                    opaque[id(c.texture)] = tex.copy()
                    opaque[id(c.texture)][..., 3] = 255
                tex = opaque[id(c.texture)]
            h, w = tex.shape[:2]
            # alpha >= cutoff, in 8-bit steps; an opaque card's outline is where the warp's empty border is
            # blended in halfway
            cutoff = OPAQUE_EDGE if c.cutoff is None else float(c.cutoff)
            # at least 1: the warp's border is alpha 0, which a cutoff of 0 must not draw
            self._textures.append((tex, (c.uv * [w, h] - 0.5).astype(np.float32),
                                   max(1, int(np.ceil(cutoff * 255 - 1e-9)))))
        self._cache: dict[int, tuple[bytes, tuple]] = {}
        self._cache_bytes, self._cache_limit = 0, CACHE_BYTES_PER_PIXEL * self.width * self.height
        quads = [k for k, c in enumerate(scene.cards) if c.quad]
        self._quads = np.array(quads, dtype=np.intp)
        self._others = [k for k, c in enumerate(scene.cards) if not c.quad]
        if quads:
            self._quad_points = np.stack([np.c_[scene.cards[k].points, np.ones(4)] for k in quads])  # (Q, 4, 4)
            self._quad_world = np.stack([scene.cards[k].world for k in quads], axis=1)  # (F, Q, 4, 4)
            self._quad_visible = np.stack([scene.cards[k].visible for k in quads], axis=1)  # (F, Q)

    def project(self, pts_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """World points (..., 4) float64, homogeneous -> pixel coordinates (..., 2) (pixel centres at
        half-integers, y down) and depths (...,) in front of the camera, metres."""
        return self._project(pts_world)

    def _project(self, pts_world: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        v = pts_world @ self.view.T
        depth = -v[..., 2]
        # a pinhole divides by depth; an orthographic camera does not
        safe = np.ones_like(depth) if self.orthographic else np.where(depth > 1e-12, depth, 1e-12)
        x = self.width / 2 + self.focal * v[..., 0] / safe - 0.5
        y = self.height / 2 - self.focal * v[..., 1] / safe - 0.5
        return np.stack([x, y], axis=-1), depth

    def render(self, f: int, *, coverage: bool = False) -> np.ndarray:
        """Frame ``f``: (height, width, 3) uint8 RGB; with ``coverage``, the cards' silhouette instead:
        (height, width) bool, True where a card is drawn."""
        out = np.zeros((self.height, self.width), np.uint8) if coverage else self.backdrop.copy()
        items = []  # (depth, card index, screen points, box)
        near = self.scene.camera.near
        if len(self._quads):
            world = self._quad_world[f] @ self._quad_points.transpose(0, 2, 1)  # (Q, 4, 4 corners)
            scr, depth = self._project(world.transpose(0, 2, 1))  # (Q, 4, 2), (Q, 4)
            lin = self._quad_world[f][:, :3, :3]
            alive = self._quad_visible[f] & (np.abs(np.linalg.det(lin)) > 1e-18) & (depth > near).all(axis=1)
            d1, d2 = scr[:, 1] - scr[:, 0], scr[:, 2] - scr[:, 0]
            alive &= d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0] < 0  # counter-clockwise on screen (y down)
            lo = np.maximum(np.floor(scr.min(axis=1)).astype(np.int64), 0)
            hi = np.minimum(np.ceil(scr.max(axis=1)).astype(np.int64) + 1, [self.width, self.height])
            alive &= (hi > lo).all(axis=1)
            mean_depth = depth.mean(axis=1)
            for q in np.flatnonzero(alive).tolist():
                items.append((mean_depth[q], int(self._quads[q]), scr[q], (*lo[q].tolist(), *hi[q].tolist())))
        for k in self._others:
            card = self.scene.cards[k]
            if not card.visible[f] or abs(np.linalg.det(card.world[f][:3, :3])) <= 1e-18:
                continue
            pts = (card.world[f] @ np.c_[card.points, np.ones(len(card.points))].T).T
            scr, depth = self._project(pts)
            if (depth <= near).any():
                continue
            items.append((depth.mean(), k, scr, None))
        items.sort(key=lambda it: -it[0])
        for _, k, scr, box in items:
            if box is not None:
                self._draw_quad(out, k, scr, box)
            else:
                self._draw_triangles(out, k, scr)
        return out > 0 if coverage else out

    def _draw_quad(self, out: np.ndarray, k: int, scr: np.ndarray, box: tuple[int, int, int, int]) -> None:
        x0, y0, x1, y1 = box
        key = scr.tobytes()
        cached = self._cache.get(k)
        if cached is not None and cached[0] == key:  # a card that did not move: its warp is the same
            rgb, mask = cached[1]
        else:
            tex, uv, threshold = self._textures[k]
            h = cv2.getPerspectiveTransform(uv, (scr - [x0, y0]).astype(np.float32))
            patch = cv2.warpPerspective(tex, h, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                                        borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
            rgb, mask = cv2.cvtColor(patch, cv2.COLOR_RGBA2RGB), (patch[..., 3] >= threshold).view(np.uint8)
            if cached is not None:
                del self._cache[k]
                self._cache_bytes -= cached[1][0].nbytes + cached[1][1].nbytes
            if self._cache_bytes + rgb.nbytes + mask.nbytes <= self._cache_limit:
                self._cache[k] = (key, (rgb, mask))
                self._cache_bytes += rgb.nbytes + mask.nbytes
        _put(out[y0:y1, x0:x1], rgb, mask)

    def _draw_triangles(self, out: np.ndarray, k: int, scr: np.ndarray) -> None:
        card = self.scene.cards[k]
        tex, uv, threshold = self._textures[k]
        for tri in card.faces:
            s = scr[tri]
            d1, d2 = s[1] - s[0], s[2] - s[0]
            if d1[0] * d2[1] - d1[1] * d2[0] >= 0:  # back-facing or degenerate
                continue
            x0, y0 = np.maximum(np.floor(s.min(axis=0)).astype(int), 0)
            x1, y1 = np.ceil(s.max(axis=0)).astype(int) + 1
            x1, y1 = min(x1, self.width), min(y1, self.height)
            if x1 <= x0 or y1 <= y0:
                continue
            a = cv2.getAffineTransform(uv[tri].astype(np.float32), (s - [x0, y0]).astype(np.float32))
            patch = cv2.warpAffine(tex, a, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR,
                                   borderMode=cv2.BORDER_CONSTANT, borderValue=(0, 0, 0, 0))
            inside = np.zeros((y1 - y0, x1 - x0), np.uint8)
            cv2.fillConvexPoly(inside, np.round((s - [x0, y0]) * 16).astype(np.int32), 1, lineType=cv2.LINE_8,
                               shift=4)
            mask = ((patch[..., 3] >= threshold) & (inside > 0)).view(np.uint8)
            _put(out[y0:y1, x0:x1], cv2.cvtColor(patch, cv2.COLOR_RGBA2RGB), mask)


def drawing_memory(size: tuple[int, int]) -> int:
    """Bytes one process drawing frames of ``size`` (width, height) holds at its peak, besides the scene: the frame,
    a full-frame warp and the warp cache."""
    return (FRAME_BYTES_PER_PIXEL + CACHE_BYTES_PER_PIXEL) * int(size[0]) * int(size[1])


def scene_memory(scene: RenderScene) -> int:
    """Bytes a :class:`Compositor` of ``scene`` adds to it: the quads' world matrices and visibility, stacked by
    frame (:data:`~leafusd.renderscene.CARD_BYTES_PER_FRAME` a card and frame), and the opaque cards' textures."""
    quads = sum(1 for c in scene.cards if c.quad)
    textures = {id(c.texture): c.texture.nbytes for c in scene.cards if c.cutoff is None}
    return scene.frames * quads * CARD_BYTES_PER_FRAME + sum(textures.values())


def _put(region: np.ndarray, rgb: np.ndarray, mask: np.ndarray) -> None:
    """Draw ``rgb`` where ``mask`` (uint8 0/1) into a frame region, or mark it in a coverage region (2-D)."""
    if region.ndim == 2:
        region |= mask
    else:
        cv2.copyTo(rgb, mask, region)


def cover(image: np.ndarray, width: int, height: int) -> np.ndarray:
    """Scale and centre-crop an (h, w, 3|4) image to fill width x height: (height, width, 3) uint8."""
    h, w = image.shape[:2]
    s = max(width / w, height / h)
    resized = cv2.resize(image[..., :3], (max(width, round(w * s)), max(height, round(h * s))),
                         interpolation=cv2.INTER_AREA)
    y, x = (resized.shape[0] - height) // 2, (resized.shape[1] - width) // 2
    return np.ascontiguousarray(resized[y: y + height, x: x + width])


def psnr(a: np.ndarray, b: np.ndarray) -> float:
    """Peak signal-to-noise ratio of two uint8 images in dB (inf when identical)."""
    if a.shape != b.shape:
        raise ValueError(f"images differ in size: {a.shape} and {b.shape}")
    mse = np.mean((a.astype(np.float64) - b.astype(np.float64)) ** 2)
    return float("inf") if mse == 0 else float(10 * np.log10(255.0 ** 2 / mse))
