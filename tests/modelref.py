"""The scene model as an animation player should show it: the reference the interop tests hold loaders to."""

from __future__ import annotations

import numpy as np

#: Blender's Y-up to Z-up conversion, Rx(+90°): (x, y, z) -> (x, -z, y).
C = np.array([[1, 0, 0, 0], [0, 0, -1, 0], [0, 1, 0, 0], [0, 0, 0, 1.0]])


def slerp(q0, q1, t):
    d = float(np.dot(q0, q1))
    if d < 0:
        q1, d = -q1, -d
    if d > 0.9995:
        q = q0 + t * (q1 - q0)
        return q / np.linalg.norm(q)
    a = np.arccos(d)
    return (np.sin((1 - t) * a) * q0 + np.sin(t * a) * q1) / np.sin(a)


def nlerp(q0, q1, t):
    """Component-wise interpolation, then normalised: what a player of quaternion f-curves (Blender) shows."""
    if np.dot(q0, q1) < 0:
        q1 = -q1
    q = (1 - t) * q0 + t * q1
    return q / np.linalg.norm(q)


def model_matrix(tracks, i, frame, scale, *, rotation="slerp", steps=False):
    """The scene model at a fractional frame, interpolated as USD and glTF do: lerp translate and scale, slerp
    orient (or ``rotation="nlerp"``). A 4x4 world matrix (column vectors, translation in the last column).

    ``steps``: the leaf shows or hides as a step at the frame where its visibility changes, as the USD stage
    authors it (a sample STEP before the change holds the old scale); glTF's LINEAR scale keys grow it over the
    frame before instead."""
    f0 = int(np.floor(frame))
    f1, t = min(f0 + 1, tracks.frames - 1), frame - f0
    pos = (1 - t) * tracks.position[i, f0] + t * tracks.position[i, f1]
    sc = (1 - t) * scale[i, f0] + t * scale[i, f1]
    if steps and tracks.visible[i, f0] != tracks.visible[i, f1] and t < 1:
        sc = scale[i, f0]
    w, x, y, z = (slerp if rotation == "slerp" else nlerp)(tracks.orientation[i, f0], tracks.orientation[i, f1], t)
    r = np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                  [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                  [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])
    m = np.eye(4)
    m[:3, :3] = r * sc
    m[:3, 3] = pos
    return m


def assert_close(got, want, *, metres, radians):
    """Translations within ``metres``; the rotation-and-scale block within ``radians`` of its own size. A leaf
    that the model hides (scale zero) must be at most 1e-5 across."""
    np.testing.assert_allclose(got[:3, 3], want[:3, 3], atol=metres)
    size = np.abs(want[:3, :3]).max()
    if size == 0:
        assert np.abs(got[:3, :3]).max() < 1e-5, got
    else:
        np.testing.assert_allclose(got[:3, :3], want[:3, :3], atol=radians * size)
