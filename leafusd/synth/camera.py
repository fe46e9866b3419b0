"""The camera and the plate's pose: a pinhole looking down at the fall, and the maps from plate coordinates to
image px over a clip."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .. import physics
from .params import ClipParams

#: Horizontal focal length in px for a 480 px wide frame (about 19° of view); scales with the width.
FOCAL_PX_480 = 1400.0


@dataclass(frozen=True)
class Camera:
    """Pinhole at the origin, looking along +z tilted down by ``elevation``; image y down, in px."""

    focal: float
    width: int
    height: int
    elevation: float  # radians

    @property
    def rotation(self) -> np.ndarray:
        """Rows: the camera's right, up and forward directions in the world (Y up)."""
        e = self.elevation
        return np.array([[1.0, 0.0, 0.0], [0.0, np.cos(e), np.sin(e)], [0.0, -np.sin(e), np.cos(e)]])

    @property
    def intrinsics(self) -> np.ndarray:
        """Camera (x right, y up, z forward) to image px (x right, y down, origin at the corner)."""
        return np.array([[self.focal, 0, self.width / 2], [0, -self.focal, self.height / 2], [0, 0, 1.0]])


def frame_camera(size: tuple[int, int]) -> Camera:
    """The camera of frames of ``size`` (width, height): level, its focal length scaled with the width."""
    width, height = size
    return Camera(FOCAL_PX_480 * width / 480.0, width, height, 0.0)


def plate_homographies(
    fall: physics.Fall, p: ClipParams, cam: Camera, times: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Maps from unit plate coordinates to image px at capture times ``times`` (s).

    Returns
    -------
    hs : (n, 3, 3) float64
    facing : (n,) float64
        |cos| of the angle between the plate normal and the line of sight: 1 face-on, 0 edge-on.
    """
    times = np.asarray(times, dtype=np.float64)
    pose = fall.at(p.t_start + p.rate * times)
    start = fall.at(np.array([p.t_start]))
    psi = np.radians(p.yaw_deg + p.precession_deg_s * times)[:, None]
    zero = np.zeros_like(psi)
    horizontal = np.concatenate([np.cos(psi), zero, np.sin(psi)], axis=1)  # in the fall plane
    span = np.concatenate([-np.sin(psi), zero, np.cos(psi)], axis=1)  # normal to the fall plane
    up = np.array([0.0, 1.0, 0.0])
    th = pose["theta"][:, None]
    chord = np.cos(th) * horizontal + np.sin(th) * up
    phi = np.radians(p.phi_deg)
    e1 = np.cos(phi) * chord + np.sin(phi) * span
    e2 = -np.sin(phi) * chord + np.cos(phi) * span
    half = p.size_m / 2.0  # the model's length unit; the outline's max radius is 1
    rot = cam.rotation
    origin = p.offset_m[0] * rot[0] + p.offset_m[1] * rot[1] + p.distance_m * rot[2]
    dx = (pose["x"] - start["x"][0])[:, None]
    dy = (pose["y"] - start["y"][0])[:, None]
    centre = origin + half * (dx * horizontal + dy * up)
    cols = np.stack([half * e1 @ rot.T, half * e2 @ rot.T, centre @ rot.T], axis=2)
    hs = cam.intrinsics[None] @ cols
    normal = np.cross(e1, e2)
    sight = centre / np.linalg.norm(centre, axis=1, keepdims=True)
    return hs, np.abs(np.sum(normal * sight, axis=1))


def project(hs: np.ndarray, outline: np.ndarray) -> np.ndarray:
    """(n, 3, 3) maps and a (k, 2) outline -> (n, k, 2) image polygons."""
    pts = np.c_[outline, np.ones(len(outline))]
    q = np.einsum("nij,kj->nki", hs, pts)
    return q[..., :2] / q[..., 2:3]
