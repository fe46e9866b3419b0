"""Depth layers, measured in the exported files: in world space, and in screen space through the file's camera.

``perspective`` keeps the world physical (one card size and one world speed at every depth; the camera alone
makes the paper's c_k on screen). ``flat`` is the paper's 2.5-D picture: one plane, each layer scaled by c_k in the
world, an orthographic camera. Both exporters are measured, each file read back by its own reader.

The patterns are the sample's with the size held at rest and the motion steady, so that every leaf of a layer has
the same world size and speed and a layer's figure is exact, not a sample's average.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from leafusd import export, render
from leafusd.compositor import Compositor
from leafusd.exchange import scenefile
from leafusd.files import jsonio

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"
SIZE = (960, 540)
TOLERANCE = 0.05  # the bound; the depth jitter inside a layer (±10% of the gap) is what it allows for


def steady_patterns() -> dict:
    doc = jsonio.read(PATTERNS, "leafusd.patterns")
    rest = doc["rest_size"]
    for p in doc["patterns"]:
        n = len(p["theta"])
        p["l1"], p["l2"], p["dx"], p["dy"] = [rest[0]] * n, [rest[1]] * n, [0.6] * n, [2.5] * n
    return doc


@pytest.fixture(scope="module", params=["perspective", "flat"])
def exported(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"depth_{request.param}")
    cfg = scenefile.load_scene(SCENE, leaves=160, duration=2.0, layers=2)
    cfg.layer_mode, cfg.gusts, cfg.background = request.param, 0, None
    cfg.species = cfg.species[:1]  # one species: one card size
    summary = export.export(steady_patterns(), cfg, out, formats=["usdc", "glb"])
    return request.param, out, summary["tracks"]


def measures(path: Path, tracks) -> dict[int, dict[str, float]]:
    """Per layer, the median over leaves and frames of the card's length and the speed of its centre, in the world
    (m, m/s) and on screen (px, px/s), from the file as its reader sees it."""
    scene = render.read_scene(path)
    comp = Compositor(scene, SIZE)
    got: dict[int, dict[str, list]] = {}
    for card in scene.cards:
        if not card.name.endswith(("_front", "/0")):  # USD's front card, or the front primitive of a glTF leaf
            continue
        i = tracks.ids.index(card.name.removesuffix("_front").removesuffix("/0"))
        corners = np.swapaxes(card.world @ np.c_[card.points, np.ones(4)].T, 1, 2)  # (F, 4, 4)
        screen, _ = comp.project(corners)
        centre_world, centre_screen = corners[:, :, :3].mean(axis=1), screen.mean(axis=1)
        # frames where the leaf is shown and falling (not landed), and so is the one before
        live = np.abs(np.linalg.det(card.world[:, :3, :3])) > 1e-12
        landed = tracks.land[i] if tracks.land[i] >= 0 else len(live)
        falling = np.r_[False, live[1:] & live[:-1]] & (np.arange(len(live)) < landed)
        if falling.sum() < 3:
            continue
        row = got.setdefault(int(tracks.layer[i]), {k: [] for k in ("world", "screen", "world_v", "screen_v")})
        row["world"] += np.linalg.norm(corners[falling, 1, :3] - corners[falling, 0, :3], axis=-1).tolist()
        row["screen"] += np.linalg.norm(screen[falling, 1] - screen[falling, 0], axis=-1).tolist()
        step = np.flatnonzero(falling)
        row["world_v"] += (np.linalg.norm(centre_world[step] - centre_world[step - 1], axis=-1) * scene.fps).tolist()
        row["screen_v"] += (np.linalg.norm(centre_screen[step] - centre_screen[step - 1], axis=-1)
                            * scene.fps).tolist()
    return {k: {m: float(np.median(v)) for m, v in row.items()} for k, row in got.items()}


@pytest.mark.parametrize("suffix", ["usdc", "glb"])
@pytest.mark.slow
def test_layers_in_world_and_screen_space(exported, suffix):
    mode, out, tracks = exported
    m = measures(out / f"autumn_street.{suffix}", tracks)
    near, far = m[0], m[len(tracks.depths) - 1]
    c_far = tracks.coefficients[-1]
    assert c_far == pytest.approx(tracks.depths[0] / tracks.depths[-1])
    world = c_far if mode == "flat" else 1.0  # what the far layer's world size and speed are, relative to the near
    for key in ("world", "world_v"):
        assert far[key] / near[key] == pytest.approx(world, rel=TOLERANCE), (mode, key, far[key] / near[key])
    for key in ("screen", "screen_v"):  # both modes give the paper's picture on screen
        assert far[key] / near[key] == pytest.approx(c_far, rel=TOLERANCE), (mode, key, far[key] / near[key])


@pytest.mark.slow
def test_the_camera_and_planes_of_each_mode(exported):
    mode, out, tracks = exported
    for suffix in ("usdc", "glb"):
        camera = render.read_scene(out / f"autumn_street.{suffix}").camera
        if mode == "flat":
            half = tracks.depths[0] * np.tan(np.radians(tracks.camera["fov"]) / 2)
            assert camera.projection == "orthographic" and camera.half_height == pytest.approx(half, rel=1e-6)
        else:
            assert camera.projection == "perspective" and camera.fov == pytest.approx(tracks.camera["fov"], abs=1e-4)
    z = -tracks.position[:, 0, 2]
    for k in range(len(tracks.depths)):
        mine = z[tracks.layer == k]
        if mode == "flat":  # one plane, layers ordered far behind near by the documented gap
            from leafusd.scene import FLAT_LAYER_GAP

            assert np.all(np.abs(mine - (tracks.depths[0] + k * FLAT_LAYER_GAP)) <= 0.1 * FLAT_LAYER_GAP + 1e-12)
        else:
            gap = np.diff(tracks.depths).min()
            assert np.all(np.abs(mine - tracks.depths[k]) <= 0.1 * gap + 1e-12)


def test_the_coefficient_is_kept_as_metadata_in_both_modes(exported):
    from pxr import Usd

    mode, out, tracks = exported
    stage = Usd.Stage.Open(str(out / "autumn_street.usdc"))
    for i in (0, 1, 2):
        prim = stage.GetPrimAtPath(f"/World/Leaves/{tracks.ids[i]}")
        c = prim.GetAttribute("leafusd:depthCoefficient").Get()
        assert c == pytest.approx(tracks.coefficients[tracks.layer[i]], rel=1e-6)
