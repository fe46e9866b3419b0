"""The overlay: a clip's frames with what was measured drawn on them.
"""

from __future__ import annotations

import cv2
import numpy as np

from .segment import Region


def draw_overlay(
    frames: np.ndarray, order: str, picks: list[Region | None], features: dict[int, dict],
    alphas: dict[int, tuple[np.ndarray, tuple[int, int]]], camera: np.ndarray, offset: tuple[int, int],
    status: np.ndarray,
) -> np.ndarray:
    """The clip's frames with what was measured drawn on them, (t, h, w, 3) uint8 RGB.

    Green: the outline (the coverage's half-coverage contour). White: the l1 x l2 box along theta. Yellow: the
    principal axis through the centroid, and the centroid's path so far. Blue tint: the suppressed shadow.
    Frames left out are dimmed, with the reason written on them; the path starts again after them.
    """
    out = frames.copy() if order == "rgb" else frames[..., ::-1].copy()
    sub = 4  # drawing in 1/16 px for sub-pixel lines
    path: list[tuple[int, int]] = []
    for k in range(len(out)):
        img = out[k]
        r = picks[k]
        if r is not None and r.shadow is not None and r.shadow.any():
            x0, y0, x1, y1 = r.shadow_box
            ys, xs = np.nonzero(r.shadow)
            ys, xs = ys + y0 + offset[1], xs + x0 + offset[0]
            img[ys, xs] = (0.5 * img[ys, xs] + 0.5 * np.array([40, 90, 255])).astype(np.uint8)
        f = features.get(k)
        label = f"frame {k}" if f is not None else f"frame {k}: left out ({status[k]})"
        if f is None:
            path = []  # the centroid's path starts again after a gap
            cv2.addWeighted(img, 0.6, np.zeros_like(img), 0.4, 0.0, dst=img)
        cv2.putText(img, label, (6, 16), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        if f is None:
            continue
        shift = camera[k]  # the features' coordinates (the median camera's, full frame) -> this frame's
        a, (x0, y0) = alphas[k]
        cs = cv2.findContours((a >= 0.5).astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)[0]
        for c in cs:
            pts = ((c[:, 0, :] + 0.5 + [x0 + offset[0], y0 + offset[1]]) * (1 << sub)).astype(np.int32)
            cv2.polylines(img, [pts], True, (40, 230, 60), 1, cv2.LINE_AA, shift=sub)
        t = np.radians(f["theta"])
        along, across = np.array([np.cos(t), -np.sin(t)]), np.array([np.sin(t), np.cos(t)])
        centre = np.array([f["box_cx"], f["box_cy"]]) + shift
        corners = np.array([centre + sa * f["l1"] / 2 * along + sb * f["l2"] / 2 * across
                            for sa, sb in ((1, 1), (-1, 1), (-1, -1), (1, -1))])
        cv2.polylines(img, [(corners * (1 << sub)).astype(np.int32)], True, (255, 255, 255), 1, cv2.LINE_AA,
                      shift=sub)
        c = np.array([f["cx"], f["cy"]]) + shift
        ends = np.array([c - along * f["l1"] / 2, c + along * f["l1"] / 2])
        cv2.line(img, *[tuple(int(v) for v in p * (1 << sub)) for p in ends], (255, 220, 0), 1, cv2.LINE_AA,
                 shift=sub)
        path.append(tuple(int(v) for v in c * (1 << sub)))
        if len(path) > 1:
            cv2.polylines(img, [np.array(path, np.int32)], False, (255, 220, 0), 1, cv2.LINE_AA, shift=sub)
    return out
