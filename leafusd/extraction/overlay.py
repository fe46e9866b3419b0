"""The overlay: a clip's frames with what was measured drawn on them, and why a frame was left out.
"""

from __future__ import annotations

import cv2
import numpy as np

from .segment import Region

SUB = 4  # drawing in 1/16 px for sub-pixel lines
#: RGB colours. The outline is the only green one (a test finds it by that); the pieces' colours differ from it
#: and from each other, in the order the pieces come.
OUTLINE = (40, 230, 60)
BOX = (255, 255, 255)
AXIS = (255, 220, 0)
SHADOW = (40, 90, 255)
OTHER = (170, 170, 170)  # moving regions that are not the track's
PIECES = ((255, 60, 255), (255, 140, 0), (0, 200, 255), (255, 90, 90), (150, 110, 255), (255, 255, 120))


def region_pieces(region: Region) -> list[np.ndarray]:
    """The outlines of the pieces ``region`` was grouped from, each (k, 1, 2) int32 in the view's pixel
    coordinates: its ``pieces`` (contours, or objects with a ``contour``) when the Region carries them, else
    its own contour as its one piece."""
    pieces = getattr(region, "pieces", None)
    if not pieces:
        return [region.contour]
    return [getattr(p, "contour", p) for p in pieces]


def draw_pieces(img: np.ndarray, contours: list[np.ndarray], offset: tuple[int, int]) -> None:
    """Draw each of ``contours`` ((k, 1, 2) int, pixel centres of the view) on ``img`` ((h, w, 3) uint8 RGB, the
    full frame; the view starts at ``offset``), each in its own colour of ``PIECES``; in place."""
    for i, c in enumerate(contours):
        pts = ((c.reshape(-1, 2) + 0.5 + offset) * (1 << SUB)).astype(np.int32)
        cv2.polylines(img, [pts], True, PIECES[i % len(PIECES)], 1, cv2.LINE_AA, shift=SUB)


def _draw_shadow(img: np.ndarray, region: Region, offset: tuple[int, int]) -> None:
    """Tint blue what was taken for ``region``'s cast shadow and outline it; in place."""
    if region.shadow is None or not region.shadow.any():
        return
    x0, y0 = region.shadow_box[:2]
    ys, xs = np.nonzero(region.shadow)
    ys, xs = ys + y0 + offset[1], xs + x0 + offset[0]
    img[ys, xs] = (0.5 * img[ys, xs] + 0.5 * np.array(SHADOW)).astype(np.uint8)
    cs = cv2.findContours(region.shadow.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]
    for c in cs:
        pts = ((c[:, 0, :] + 0.5 + [x0 + offset[0], y0 + offset[1]]) * (1 << SUB)).astype(np.int32)
        cv2.polylines(img, [pts], True, SHADOW, 1, cv2.LINE_AA, shift=SUB)


def _draw_measured(img: np.ndarray, f: dict, alpha: tuple[np.ndarray, tuple[int, int]], shift: np.ndarray,
                   offset: tuple[int, int], path: list[tuple[int, int]]) -> None:
    """The outline, the l1 x l2 box, the axis and the centroid's ``path`` (extended here) of a measured frame."""
    a, (x0, y0) = alpha
    cs = cv2.findContours((a >= 0.5).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]
    for c in cs:
        pts = ((c[:, 0, :] + 0.5 + [x0 + offset[0], y0 + offset[1]]) * (1 << SUB)).astype(np.int32)
        cv2.polylines(img, [pts], True, OUTLINE, 1, cv2.LINE_AA, shift=SUB)
    t = np.radians(f["theta"])
    along, across = np.array([np.cos(t), -np.sin(t)]), np.array([np.sin(t), np.cos(t)])
    centre = np.array([f["box_cx"], f["box_cy"]]) + shift
    corners = np.array([centre + sa * f["l1"] / 2 * along + sb * f["l2"] / 2 * across
                        for sa, sb in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
    cv2.polylines(img, [(corners * (1 << SUB)).astype(np.int32)], True, BOX, 1, cv2.LINE_AA, shift=SUB)
    c = np.array([f["cx"], f["cy"]]) + shift
    ends = np.array([c - along * f["l1"] / 2, c + along * f["l1"] / 2])
    cv2.line(img, *[tuple(int(v) for v in p * (1 << SUB)) for p in ends], AXIS, 1, cv2.LINE_AA, shift=SUB)
    path.append(tuple(int(v) for v in c * (1 << SUB)))
    if len(path) > 1:
        cv2.polylines(img, [np.array(path, np.int32)], False, AXIS, 1, cv2.LINE_AA, shift=SUB)


def draw_overlay(
    frames: np.ndarray, order: str, picks: list[Region | None], features: dict[int, dict],
    alphas: dict[int, tuple[np.ndarray, tuple[int, int]]], camera: np.ndarray, offset: tuple[int, int],
    status: np.ndarray, *, candidates: list[list[Region]] | None = None,
) -> np.ndarray:
    """The clip's frames with what was measured drawn on them, (t, h, w, 3) uint8 RGB.

    Green: the outline (the coverage's half-coverage contour). White: the l1 x l2 box along theta. Yellow: the
    principal axis through the centroid, and the centroid's path so far. Blue tint and outline: what was taken
    for the tracked region's cast shadow. Magenta, then orange, cyan...: the outline of each piece the tracked
    region was grouped from (:func:`region_pieces`), or of the region itself where it is one piece and the frame
    was not measured (the green outline shows it where it was). Grey: the other moving regions of ``candidates`` (each
    frame's, :meth:`.segment.Segmenter.regions`), when given. Frames left out (``status`` not "ok": the reasons of
    :data:`.clip.GAP_REASONS`) are dimmed, with the reason written on them; the path starts again after them.
    """
    out = frames.copy() if order == "rgb" else frames[..., ::-1].copy()
    path: list[tuple[int, int]] = []
    for k in range(len(out)):
        img = out[k]
        r = picks[k]
        reason = str(status[k])
        if reason != "ok":
            path = []  # the centroid's path starts again after a gap
            cv2.addWeighted(img, 0.6, np.zeros_like(img), 0.4, 0.0, dst=img)
        if candidates is not None:
            others = [c.contour for c in candidates[k] if c is not r]
            for c in others:
                pts = ((c.reshape(-1, 2) + 0.5 + offset) * (1 << SUB)).astype(np.int32)
                cv2.polylines(img, [pts], True, OTHER, 1, cv2.LINE_AA, shift=SUB)
        if r is not None:
            _draw_shadow(img, r, offset)
            pieces = region_pieces(r)
            # a region of one piece is what the outline shows, where the frame was measured; drawn beside the
            # outline it would only blur it (and the codec's shared chroma would take its green away)
            if len(pieces) > 1 or k not in features:
                draw_pieces(img, pieces, offset)
        label = f"frame {k}" if reason == "ok" else f"frame {k}: left out ({reason})"
        cv2.putText(img, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        f = features.get(k)
        if f is not None:
            _draw_measured(img, f, alphas[k], camera[k], offset, path if reason == "ok" else [])
    return out
