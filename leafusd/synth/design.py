"""The design of a clip: parameters drawn until the whole fall stays inside the frame, facing the camera, and
travels far enough."""

from __future__ import annotations

from dataclasses import asdict

import numpy as np

from .. import physics
from ..errors import InputError
from .camera import Camera, plate_homographies, project
from .models import ObjectModel
from .params import (
    CLIP_FRAMES,
    EXPOSURE,
    EXPOSURE_SAMPLES,
    KINDS,
    MARGIN_PX,
    MIN_FACING,
    MIN_TRAVEL,
    T_SETTLE,
    ClipParams,
)


def exposure_offsets(fps: float, exposure: float = EXPOSURE, samples: int = EXPOSURE_SAMPLES) -> np.ndarray:
    """Sub-sample times (s) of one exposure, centred on the frame's capture time."""
    return (np.linspace(0.0, 1.0, samples) - 0.5) * exposure / fps


def design_clip(
    name: str, kind: str, model: ObjectModel, cam: Camera, fps: float, rng: np.random.Generator,
    *, max_falls: int = 40, views_per_fall: int = 8,
) -> tuple[ClipParams, physics.Fall]:
    """Draw parameters until the whole clip stays inside the frame and the plate never turns edge-on.

    Each fall (inertia, release angle) is integrated once and tried with several views (start time, length,
    size, speed, yaw, elevation, outline orientation) before another fall is drawn.
    """
    spec = KINDS[kind]
    failed = {"outside": 0, "travel": 0, "other": 0}
    reach = 0.0  # the most any draw travelled, in the travel a clip needs
    focal_scale = cam.width / 480.0
    t_end = T_SETTLE[1] + 60.0
    tt = np.linspace(T_SETTLE[0], t_end, 2000)
    frame = np.array([cam.width, cam.height], dtype=np.float64)
    for _ in range(max_falls):
        inertia = float(rng.uniform(*spec.inertia))
        theta0 = float(rng.uniform(-0.8, 0.8))
        fall = physics.simulate(inertia=inertia, t_end=t_end, theta0=theta0)
        y = fall.at(tt)["y"]
        descent_nd = -(y[-1] - y[0]) / (tt[-1] - tt[0])  # mean descent over the periodic regime
        if descent_nd <= 0:
            continue
        for _view in range(views_per_fall):
            # 0.4-0.7 s of fall, as at the paper's 125 fps: a slower camera sees it in fewer frames
            n = int(round(int(rng.integers(CLIP_FRAMES[0], CLIP_FRAMES[1] + 1)) * min(1.0, fps / 125.0)))
            size_m = float(rng.uniform(*spec.size_m))
            px_per_unit = cam.focal * size_m / 2.0 / spec.distance_m
            # the time scale makes the clip fall at the kind's speed
            descent_px = float(rng.uniform(*spec.descent_px)) * focal_scale * 125.0 / fps
            rate = descent_px * fps / (descent_nd * px_per_unit)
            p = ClipParams(
                name=name, frames=n, inertia=inertia, theta0_rad=theta0, t_start=float(rng.uniform(*T_SETTLE)),
                rate=rate, yaw_deg=float(rng.uniform(-30, 30)), precession_deg_s=float(rng.uniform(-15, 15)),
                elevation_deg=float(rng.uniform(30, 42)), phi_deg=float(rng.uniform(0, 360)),
                size_m=size_m, distance_m=spec.distance_m, shape=model.name, offset_m=(0.0, 0.0),
            )
            if p.t_start + rate * n / fps > t_end:
                failed["other"] += 1
                continue
            cam_p = Camera(cam.focal, cam.width, cam.height, np.radians(p.elevation_deg))
            times = (np.arange(n)[:, None] / fps + exposure_offsets(fps)[None]).ravel()
            jitter = rng.uniform(-0.5, 0.5, 2)
            for centring in range(3):  # perspective makes one shift approximate; later ones settle it
                hs, facing = plate_homographies(fall, p, cam_p, times)
                polys = project(hs, model.outline)
                lo, hi = polys.reshape(-1, 2).min(axis=0), polys.reshape(-1, 2).max(axis=0)
                if centring == 2:
                    break
                shift = frame / 2.0 - (lo + hi) / 2.0
                if centring == 0:  # place the fall at random where it fits
                    shift += jitter * np.maximum(frame - (hi - lo) - 2 * MARGIN_PX, 0.0)
                per_px = p.distance_m / cam.focal
                p = ClipParams(**{**asdict(p), "offset_m": (
                    p.offset_m[0] + shift[0] * per_px, p.offset_m[1] - shift[1] * per_px)})
            inside = (lo >= MARGIN_PX).all() and (hi <= frame - MARGIN_PX).all()
            centres = polys.mean(axis=1)
            size = np.max(polys.max(axis=1) - polys.min(axis=1))
            travel = np.sum(np.linalg.norm(np.diff(centres, axis=0), axis=1))
            if inside and facing.min() >= MIN_FACING and travel >= MIN_TRAVEL * size:
                return p, fall
            reach = max(reach, travel / (MIN_TRAVEL * size))
            failed["outside" if not inside else "travel" if travel < MIN_TRAVEL * size else "other"] += 1
    if failed["travel"] > failed["outside"] and fps > 125.0:
        # above 125 fps a clip keeps its frames and lasts less: the distance it travels falls as 1/fps
        raise InputError(
            f"fps: cannot draw a {kind} clip at {fps:g} fps: its {CLIP_FRAMES[0]}-{CLIP_FRAMES[1]} frames last at "
            f"most {CLIP_FRAMES[1] / fps:.2g} s, in which the {kind} travelled at best {reach:.0%} of the "
            f"{MIN_TRAVEL:g} times its size a clip needs; use a lower fps=N (about {max(125.0, fps * reach):.0f} "
            "or less)", parameter="fps")
    raise InputError(
        f"cannot fit a {kind} clip in a {cam.width}x{cam.height} frame; use a larger size=WxH", parameter="size")
