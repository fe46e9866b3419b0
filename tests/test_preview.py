"""``leafusd preview`` and ``export --viewer``: the three.js page in a real headless Chromium, and its server.

The page runs in Debian's ``chromium`` (WebGL on SwiftShader), driven by npm ``playwright-core`` through
``tests/interop/preview_drive.mjs``: one browser for the whole module, running one list of steps. Its screenshots
are held to the reference compositor (``leafusd render``) reading the same .glb, and its front/back tint to the
USD stage's side visibility read with pxr.
"""

from __future__ import annotations

import functools
import http.client
import json
import os
import shutil
import signal
import socket
import struct
import subprocess
import sys
import threading
import time
from http.server import SimpleHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import cv2
import numpy as np
import pytest

from leafusd import export, preview, render, viewer
from leafusd.compositor import Compositor
from leafusd.errors import InputError
from leafusd.exchange import scenefile
from leafusd.files import image, jsonio
from leafusd.renderscene import Card, RenderScene

from .conftest import run_cli

ROOT = Path(__file__).resolve().parent.parent
INTEROP = ROOT / "tests" / "interop"
SAMPLES = ROOT / "samples"
PATTERNS = SAMPLES / "patterns" / "maple.json"
SCENE = SAMPLES / "scenes" / "autumn_street.toml"
SIZE = (960, 540)
LEAVES, DURATION = 60, 4.0  # the small export: 120 frames at the sample's 30 fps
#: The one console message allowed: the driver's, when a screenshot reads the canvas back (INTEROP.md).
DRIVER_NOISE = "GPU stall due to ReadPixels"
#: Tint colours of the page (viewer.js TINT) and the clear colour the tests ask for (bg=000000).
FRONT, BACK = (230, 64, 32), (32, 112, 230)
BARE = "plate=0&bg=000000"
#: A page pixel is a leaf where its brightest channel is above this over the black clear colour (the sample's
#: leaf texels are 63 and more).
LEAF_LEVEL = 24
TINT_FRAMES = 20


def node_modules() -> Path:
    if shutil.which("node") is None or not (INTEROP / "node_modules" / "playwright-core").is_dir():
        pytest.fail("Node and tests/interop/node_modules/playwright-core are needed: run `make test` (it runs "
                    "tests/interop/setup_engines.sh)")
    if not Path("/usr/bin/chromium").is_file():
        pytest.fail("/usr/bin/chromium is missing: run `make test` (setup_engines.sh apt-gets chromium)")
    return INTEROP / "node_modules"


# ---------------------------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def small(tmp_path_factory):
    """The sample scene with fewer leaves and a shorter shot, as .glb and .usdc, with the viewer written."""
    out = tmp_path_factory.mktemp("preview") / "small"
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SCENE, leaves=LEAVES, duration=DURATION)
    summary = export.export(patterns, cfg, out, formats=["glb", "usdc"], instancing="xform", viewer=True)
    return out, summary


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    """The whole sample scene as a .glb: what the load time is measured on."""
    out = tmp_path_factory.mktemp("preview") / "full"
    cfg = scenefile.load_scene(SCENE)
    summary = export.export(jsonio.read(PATTERNS, "leafusd.patterns"), cfg, out, formats=["glb"])
    return out / "autumn_street.glb", summary


@pytest.fixture(scope="module")
def flat(tmp_path_factory):
    """The sample scene with flat layers: an orthographic camera (xmag, ymag)."""
    out = tmp_path_factory.mktemp("preview") / "flat"
    cfg = scenefile.load_scene(SCENE, leaves=40, duration=2.0)
    cfg.layer_mode = "flat"
    export.export(jsonio.read(PATTERNS, "leafusd.patterns"), cfg, out, formats=["glb"])
    return out / "autumn_street.glb"


class Served:
    """A server running in a thread until close()."""

    def __init__(self, server: ThreadingHTTPServer):
        self.server = server
        self.url = preview.url(server)
        self.thread = threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True)
        self.thread.start()

    def close(self) -> None:
        self.server.shutdown()
        self.server.server_close()


class QuietStatic(SimpleHTTPRequestHandler):
    def log_message(self, format, *args):  # noqa: A002
        pass


def static_server(folder: Path) -> Served:
    """What `python -m http.server` serves: any file of the folder."""
    return Served(ThreadingHTTPServer(("127.0.0.1", 0), functools.partial(QuietStatic, directory=str(folder))))


def glb_json(path: Path) -> dict:
    data = path.read_bytes()
    (length,) = struct.unpack_from("<I", data, 12)
    return json.loads(data[20:20 + length])


def leaf_layers(path: Path) -> dict[str, int]:
    return {n["name"]: n["extras"]["layer"] for n in glb_json(path)["nodes"]  # a leaf node's flat extras
            if "layer" in n.get("extras", {})}


@pytest.fixture(scope="module")
def run(small, full, flat, tmp_path_factory):
    """Every browser step of the module, in one Chromium: the screenshots' paths and the driver's JSON."""
    node_modules()
    folder, summary = small
    frames = summary["frames"]
    layers = sorted(set(leaf_layers(folder / "autumn_street.glb").values()))
    shots = tmp_path_factory.mktemp("shots")
    servers = [Served(preview.make_server(preview.target(folder), port=0)),
               Served(preview.make_server(preview.target(full[0]), port=0)), static_server(folder),
               Served(preview.make_server(preview.target(flat), port=0))]
    page, page_full, page_static, page_flat = (s.url for s in servers)
    mid, last = frames // 2, frames - 1
    tint_frames = sorted({int(round(f)) for f in np.linspace(0, last, TINT_FRAMES)})
    size = f"size={SIZE[0]}x{SIZE[1]}"
    steps = [
        # the whole sample, cold: the load time, and the picture for the README
        {"op": "goto", "url": f"{page_full}?frame=120&paused=1&{size}", "name": "full"},
        {"op": "page_shot", "path": str(shots / "preview.png")},
        # loads and plays 2 s, as a person opens it
        {"op": "goto", "url": f"{page}?{size}", "name": "play"},
        {"op": "state", "name": "play_start"},
        {"op": "wait", "ms": 2000},
        {"op": "state", "name": "play_end"},
    ]
    for f in (0, mid, last):  # through the URL, with the plate, then without it (the plate control)
        steps += [{"op": "goto", "url": f"{page}?frame={f}&paused=1&{size}&bg=000000", "name": f"url_{f}"},
                  {"op": "shot", "path": str(shots / f"plate_{f}.png")},
                  {"op": "click", "selector": "#plate", "name": f"bare_state_{f}"},
                  {"op": "shot", "path": str(shots / f"bare_{f}.png")}]
    steps += [  # the scrubber reaches the frame the URL did
        {"op": "goto", "url": f"{page}?frame=0&paused=1&{size}&{BARE}"},
        {"op": "scrub", "value": mid, "name": "scrubbed"},
        {"op": "text", "selector": "#frameinfo", "name": "frameinfo"},
        {"op": "shot", "path": str(shots / "scrubbed.png")},
    ]
    for k in layers:  # each layer's toggle, off and on again
        steps += [{"op": "click", "selector": f"#layer-{k}", "name": f"layer_off_{k}"},
                  {"op": "shot", "path": str(shots / f"layer_{k}.png")},
                  {"op": "click", "selector": f"#layer-{k}", "name": f"layer_on_{k}"}]
    steps += [  # orbit away from the shot camera and back
        {"op": "click", "selector": "#orbit"},
        {"op": "drag", "dx": 240, "dy": 60, "name": "orbit"},
        {"op": "shot", "path": str(shots / "orbit.png")},
        {"op": "click", "selector": "#shot", "name": "shot_camera"},
        {"op": "shot", "path": str(shots / "back.png")},
        {"op": "click", "selector": "#tint", "name": "tint"},
    ]
    for f in tint_frames:
        steps += [{"op": "frame", "n": f}, {"op": "shot", "path": str(shots / f"tint_{f}.png")}]
    steps += [  # export --viewer's own page, from a plain static server
        {"op": "goto", "url": f"{page_static}viewer.html?frame={mid}&paused=1&{size}&{BARE}", "name": "static"},
        {"op": "shot", "path": str(shots / "static.png")},
        # flat layers: the file's orthographic camera
        {"op": "goto", "url": f"{page_flat}?frame=30&paused=1&{size}&{BARE}", "name": "flat"},
        {"op": "shot", "path": str(shots / "flat.png")},
    ]
    (shots / "steps.json").write_text(json.dumps(steps))
    try:
        r = subprocess.run(["node", str(INTEROP / "preview_drive.mjs"), str(shots / "steps.json")],
                           capture_output=True, text=True, timeout=300)
    finally:
        for s in servers:
            s.close()
    assert r.stdout, r.stderr
    out = json.loads(r.stdout)
    assert r.returncode == 0 and not out["errors"], (out["errors"], r.stderr)
    if os.environ.get("LEAFUSD_WRITE_DOCS") == "1":
        shutil.copyfile(shots / "preview.png", ROOT / "docs" / "images" / "preview.png")
    return {"shots": shots, "results": out["results"], "console": out["console"], "frames": frames,
            "layers": layers, "tint_frames": tint_frames, "folder": folder, "summary": summary}


# ---------------------------------------------------------------------------------------------- measures
def silhouette(rgb: np.ndarray) -> np.ndarray:
    return rgb.max(axis=2) > LEAF_LEVEL


def fscore(got: np.ndarray, want: np.ndarray, tolerance: int = 1) -> float:
    """F-score of two silhouettes, a pixel counting as matched within ``tolerance`` px of the other's."""
    kernel = np.ones((2 * tolerance + 1, 2 * tolerance + 1), np.uint8)
    near_want = cv2.dilate(want.astype(np.uint8), kernel) > 0
    near_got = cv2.dilate(got.astype(np.uint8), kernel) > 0
    precision = (got & near_want).sum() / max(got.sum(), 1)
    recall = (want & near_got).sum() / max(want.sum(), 1)
    return float(2 * precision * recall / max(precision + recall, 1e-12))


def leaves_only(scene: RenderScene, keep=lambda card: True) -> RenderScene:
    cards = [c for c in scene.cards if c.name != "plate" and keep(c)]
    return RenderScene(scene.name, scene.fps, scene.frames, cards, scene.camera, scene.source)


def leaf_of(card: Card) -> str:
    return card.name.split("/")[0]  # a leaf's front and back are its mesh's primitives, "<leaf>/0" and "<leaf>/1"


def shot(run, name: str) -> np.ndarray:
    img = image.read_rgb(run["shots"] / f"{name}.png")
    assert img.shape[:2] == (SIZE[1], SIZE[0]), f"{name}: screenshot {img.shape[1]}x{img.shape[0]}"
    return img


# ---------------------------------------------------------------------------------------------- in the browser
@pytest.mark.interop
def test_the_sample_loads(run, full):
    """The whole sample .glb loads and draws its first frame: the file's facts and the frame asked for. How fast
    is bench/preview_load.py's (target: under 2 s), not a test's: a busy machine is not a failure."""
    result = run["results"]["full"]
    state = result["state"]
    glb, summary = full
    assert state["facts"]["leaves"] == summary["leaves"] and state["facts"]["bytes"] == glb.stat().st_size
    assert state["frame"] == 120 and not state["playing"]
    assert state["firstDrawMs"] >= state["loadMs"] > 0  # fetched, parsed, then drawn


@pytest.mark.interop
def test_no_console_errors_or_warnings(run):
    """Nothing but the driver's ReadPixels notice, over every step: loading, playing 2 s and all the controls."""
    bad = [m for m in run["console"] if DRIVER_NOISE not in m["text"]]
    assert bad == []


@pytest.mark.interop
def test_the_page_shows_the_files_facts(run, small):
    folder, summary = small
    facts = run["results"]["play"]["state"]["facts"]
    assert facts["leaves"] == summary["leaves"] and facts["frames"] == summary["frames"]
    assert facts["fps"] == summary["fps"] and facts["layers"] == run["layers"]
    assert facts["species"] == sorted({s.name for s in scenefile.load_scene(SCENE).species})
    assert facts["bytes"] == (folder / "autumn_street.glb").stat().st_size
    assert run["results"]["play"]["state"]["drawMs"] > 0


@pytest.mark.parametrize("which", ["first", "middle", "last"])
@pytest.mark.interop
def test_a_paused_frame_matches_the_compositor(run, which):
    frames = run["frames"]
    f = {"first": 0, "middle": frames // 2, "last": frames - 1}[which]
    state = run["results"][f"url_{f}"]["state"]
    assert (state["frame"], state["playing"], state["size"], state["pixelRatio"]) == (f, False, list(SIZE), 1)
    assert run["results"][f"bare_state_{f}"]["plate"] is False
    scene = render.read_scene(run["folder"] / "autumn_street.glb")
    want = Compositor(leaves_only(scene), SIZE).render(f, coverage=True)
    got = silhouette(shot(run, f"bare_{f}"))
    score = fscore(got, want)
    reference = render.render_frames(scene, [f], SIZE)[0]
    both = got & want
    colour = float(np.abs(shot(run, f"plate_{f}")[both].astype(int) - reference[both].astype(int)).mean())
    whole = float(np.abs(shot(run, f"plate_{f}").astype(int) - reference.astype(int)).mean())
    print(f"\nframe {f}: silhouette F = {score:.4f} ({want.sum()} px), colour inside the leaves {colour:.2f}/255, "
          f"whole frame {whole:.2f}/255")
    assert want.sum() > 1000  # there are leaves to compare
    assert score >= 0.95
    assert colour <= 20


@pytest.mark.interop
def test_flat_layers_are_drawn_through_the_orthographic_camera(run, flat):
    state = run["results"]["flat"]["state"]
    assert state["facts"]["camera"] == "orthographic" and state["frame"] == 30
    scene = render.read_scene(flat)
    assert scene.camera.projection == "orthographic"
    want = Compositor(leaves_only(scene), SIZE).render(30, coverage=True)
    score = fscore(silhouette(shot(run, "flat")), want)
    print(f"\nflat layers, frame 30: silhouette F = {score:.4f} ({want.sum()} px)")
    assert want.sum() > 500 and score >= 0.95


@pytest.mark.interop
def test_the_scrubber_and_the_url_reach_the_same_frame(run):
    mid = run["frames"] // 2
    assert run["results"]["scrubbed"]["frame"] == mid and not run["results"]["scrubbed"]["playing"]
    assert run["results"]["frameinfo"].startswith(f"frame {mid} / {run['frames'] - 1} · {mid / 30:.3f} s")
    np.testing.assert_array_equal(shot(run, "scrubbed"), shot(run, f"bare_{mid}"))


@pytest.mark.interop
def test_playing_advances_fps_frames_a_second(run):
    """Between two reads 2 s apart the animation advanced fps frames a second of the page's clock (the
    requestAnimationFrame timestamps of the ticks they were read after), and drew at least one new frame, at most
    one a frame passed. How many ticks the page gets in the 2 s is the machine's load, and not asserted: a busy
    machine skips frames, it does not slow the animation down."""
    a, b = run["results"]["play_start"], run["results"]["play_end"]
    assert a["playing"] and b["playing"] and a["speed"] == 1
    seconds = (b["tickTime"] - a["tickTime"]) / 1000
    advanced = b["position"] - a["position"]
    passed = int(np.floor(b["position"]) - np.floor(a["position"]))  # frame boundaries crossed, loops included
    drawn = b["drawn"] - a["drawn"]
    print(f"\nplaying: {advanced:.2f} frames over {seconds:.3f} s of page clock at {a['fps']} fps; "
          f"{drawn} of the {passed} frames passed drawn")
    assert seconds > 0 and advanced == pytest.approx(a["fps"] * seconds, rel=1e-9)
    assert passed >= 1  # the frames advance
    assert 1 <= drawn <= passed  # and get drawn (only when the frame changes: nothing else made the view dirty)


@pytest.mark.interop
def test_each_layer_toggle_hides_exactly_that_layer(run):
    mid = run["frames"] // 2
    glb = run["folder"] / "autumn_street.glb"
    scene, layer_of = render.read_scene(glb), leaf_layers(glb)
    everything = Compositor(leaves_only(scene), SIZE).render(mid, coverage=True)
    shown = run["results"]["scrubbed"]["visibleLeaves"]
    for k in run["layers"]:
        off = run["results"][f"layer_off_{k}"]
        assert off["hiddenLayers"] == [k] and run["results"][f"layer_on_{k}"]["hiddenLayers"] == []
        others = Compositor(leaves_only(scene, lambda c, k=k: layer_of[leaf_of(c)] != k), SIZE).render(mid,
                                                                                                 coverage=True)
        got = silhouette(shot(run, f"layer_{k}"))
        # the pixels where only layer k's leaves were: now the clear colour (1 px in from their edges)
        only_k = cv2.erode((everything & ~others).astype(np.uint8), np.ones((3, 3), np.uint8)) > 0
        in_layer = sum(1 for layer in layer_of.values() if layer == k)
        score = fscore(got, others)
        left = got[only_k].mean() if only_k.any() else 0.0
        print(f"\nlayer {k} hidden: F = {score:.4f} against the compositor without it; {only_k.sum()} px of its "
              f"own, {100 * left:.1f}% still drawn; {shown - off['visibleLeaves']} leaves fewer")
        assert score >= 0.95
        assert left <= 0.02
        assert 0 < shown - off["visibleLeaves"] <= in_layer


@pytest.mark.interop
def test_orbit_moves_away_from_the_shot_and_back(run):
    assert run["results"]["orbit"]["camera"] == "orbit" and run["results"]["shot_camera"]["camera"] == "shot"
    away, back = shot(run, "orbit"), shot(run, "back")
    assert fscore(silhouette(away), silhouette(shot(run, "scrubbed"))) < 0.5
    np.testing.assert_array_equal(back, shot(run, "scrubbed"))


def usd_sides(usdc: Path, leaves: list[str], frames: list[int]) -> dict[tuple[str, int], str | None]:
    """The side the USD stage shows of each leaf at each frame, or None (hidden): its cards are back to back and
    single-sided, so the side is the one its world transform (pxr) turns to the stage's camera."""
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(usdc))
    camera = np.array(UsdGeom.Xformable(stage.GetPrimAtPath("/World/Camera")).ComputeLocalToWorldTransform(0))
    eye = camera[3, :3]
    out = {}
    for leaf in leaves:
        prim = stage.GetPrimAtPath(f"/World/Leaves/{leaf}")
        for f in frames:
            if UsdGeom.Imageable(prim).ComputeVisibility(f) == UsdGeom.Tokens.invisible:
                out[leaf, f] = None
                continue
            m = np.array(UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(f))  # row vectors
            out[leaf, f] = "front" if float(m[2, :3] @ (eye - m[3, :3])) > 0 else "back"
    return out


@pytest.mark.interop
def test_the_tint_matches_the_usd_stages_sides(run):
    """At 20 frames, each leaf's tint on the page (its majority colour where the compositor draws it, 1 px in from
    the edge) is the side that USD shows. The leaf's place on screen comes from the .glb; its side from the .usdc."""
    assert run["results"]["tint"]["tint"] is True
    folder = run["folder"]
    scene = leaves_only(render.read_scene(folder / "autumn_street.glb"))
    leaves = sorted({leaf_of(c) for c in scene.cards})
    sides = usd_sides(folder / "autumn_street.usdc", leaves, run["tint_frames"])
    by_leaf = {leaf: [c for c in scene.cards if leaf_of(c) == leaf] for leaf in leaves}
    kernel = np.ones((3, 3), np.uint8)
    checked, seen = 0, set()
    for f in run["tint_frames"]:
        # an id image: each leaf's card drawn in its own flat colour, wherever its file puts it at f
        cards = []
        for n, leaf in enumerate(leaves, 1):
            # hidden: at most 1e-5 across (a key time rounded down in float32 leaves a leaf appearing at the next
            # frame a few 1e-6 of its size, as the other loaders' tests allow)
            alive = [c for c in by_leaf[leaf] if c.visible[f] and abs(np.linalg.det(c.world[f][:3, :3])) > 1e-15]
            assert bool(alive) == (sides[leaf, f] is not None), (leaf, f)  # the .glb and the .usdc agree on hiding
            for c in alive:  # both cards, back to back: the one facing the camera is drawn
                tex = c.texture.copy()
                tex[..., :3] = (n & 255, n >> 8, 77)
                cards.append(Card(c.name, c.points, c.uv, c.faces, tex, c.cutoff, c.world, c.visible))
        ids = Compositor(RenderScene(scene.name, scene.fps, scene.frames, cards, scene.camera), SIZE).render(f)
        ids = ids.astype(int)
        ids = ids[..., 0] + 256 * ids[..., 1] + 100000 * (ids[..., 2] != 77)
        page = shot(run, f"tint_{f}").astype(int)
        dist = {s: np.abs(page - np.array(rgb)).sum(axis=2) for s, rgb in (("front", FRONT), ("back", BACK))}
        for n, leaf in enumerate(leaves, 1):
            region = cv2.erode((ids == n).astype(np.uint8), kernel) > 0
            if region.sum() < 6:  # off screen, hidden or covered
                continue
            tinted = region & (np.minimum(dist["front"], dist["back"]) < 60)  # a tint colour, not the clear one
            assert tinted.sum() >= 0.75 * region.sum(), (f, leaf, tinted.sum(), region.sum())
            front = (dist["front"][tinted] < dist["back"][tinted]).mean()
            got = "front" if front > 0.5 else "back"
            assert got == sides[leaf, f], f"frame {f}, {leaf}: the page tints it {got}, USD shows its {sides[leaf, f]}"
            assert max(front, 1 - front) >= 0.75, (leaf, f, front)  # one colour: not a neighbour's edge
            checked += 1
            seen.add(got)
    print(f"\ntint: {checked} leaf views over {len(run['tint_frames'])} frames agree with USD's sides")
    assert len(run["tint_frames"]) == TINT_FRAMES and checked > 10 * TINT_FRAMES and seen == {"front", "back"}


@pytest.mark.interop
def test_export_viewer_plays_from_a_plain_static_server(run):
    state = run["results"]["static"]["state"]
    assert state["frame"] == run["frames"] // 2 and state["facts"]["file"] == "autumn_street.glb"
    np.testing.assert_array_equal(shot(run, "static"), shot(run, "scrubbed"))


# ---------------------------------------------------------------------------------------------- the server
def get(server: Served, raw_path: str) -> tuple[int, bytes]:
    """A request with exactly this path (http.client sends it as given: no normalising)."""
    host, port = server.server.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=10)
    try:
        conn.putrequest("GET", raw_path, skip_host=False, skip_accept_encoding=True)
        conn.endheaders()
        response = conn.getresponse()
        return response.status, response.read()
    finally:
        conn.close()


@pytest.fixture
def jail(small, tmp_path):
    """An export folder beside a secret, with symlinks out of it (to a file and to a folder) and one inside it."""
    folder, _ = small
    export_dir = tmp_path / "export"
    shutil.copytree(folder, export_dir, symlinks=True)
    secret = tmp_path / "secret.txt"
    secret.write_text("SECRET-1234")
    (tmp_path / "outside").mkdir()
    (tmp_path / "outside" / "secret.txt").write_text("SECRET-1234")
    (export_dir / "link_out.txt").symlink_to(secret)
    (export_dir / "dir_out").symlink_to(tmp_path / "outside", target_is_directory=True)
    (export_dir / "textures" / "up").symlink_to(tmp_path, target_is_directory=True)
    (export_dir / "same.glb").symlink_to(export_dir / "autumn_street.glb")
    server = Served(preview.make_server(preview.target(export_dir), port=0))
    yield server, export_dir, secret
    server.close()


REFUSED = [
    "/../secret.txt", "/textures/../../secret.txt", "/%2e%2e/secret.txt", "/%2E%2E/secret.txt",
    "/.%2e/secret.txt", "/%2e%2e%2fsecret.txt", "/textures/..%2f..%2fsecret.txt", "/textures%2f..%2f..%2fsecret.txt",
    "/..%5csecret.txt", "//" + "etc/passwd", "/etc/passwd", "/proc/self/environ", "/link_out.txt",
    "/dir_out/secret.txt", "/textures/up/secret.txt", "/textures/up/outside/secret.txt", "/viewer/../secret.txt",
    "/viewer/VENDOR.md", "/viewer/viewer.html", "/%00", "http://127.0.0.1/../secret.txt", "/C:/secret.txt",
    "/./secret.txt", "/nothing.glb",
]


@pytest.mark.parametrize("raw_path", REFUSED)
def test_the_server_refuses_anything_outside_the_export(jail, raw_path):
    server, _, _ = jail
    status, body = get(server, raw_path)
    assert status in (400, 403, 404), (raw_path, status)
    assert b"SECRET-1234" not in body and b"root:" not in body


def test_the_server_serves_the_export_and_the_viewer(jail):
    server, export_dir, _ = jail
    status, body = get(server, "/autumn_street.glb")
    assert status == 200 and body == (export_dir / "autumn_street.glb").read_bytes()
    assert get(server, "/same.glb")[0] == 200  # a symlink that stays inside is fine
    status, body = get(server, "/textures/" + next((export_dir / "textures").glob("*.png")).name)
    assert status == 200 and body[:8] == b"\x89PNG\r\n\x1a\n"
    for name in viewer.ASSETS:
        status, body = get(server, f"/viewer/{name}")
        assert status == 200 and body == viewer.asset(name).read_bytes(), name
    status, body = get(server, "/?frame=3&paused=1")
    assert status == 200 and b'content="autumn_street.glb"' in body and b"importmap" in body
    assert get(server, "/viewer.html")[1] == body


def test_a_glb_path_serves_that_file_alone(small, tmp_path):
    folder, _ = small
    (folder / "other.txt").write_text("not part of the model")
    server = Served(preview.make_server(preview.target(folder / "autumn_street.glb"), port=0))
    try:
        assert get(server, "/autumn_street.glb")[0] == 200
        assert get(server, "/other.txt")[0] == 404 and get(server, "/autumn_street.usdc")[0] == 404
    finally:
        server.close()
        (folder / "other.txt").unlink()


@pytest.mark.slow
def test_a_gltf_path_serves_its_buffers_and_images(small, tmp_path):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SCENE, leaves=4, duration=0.5)
    export.export(patterns, cfg, tmp_path, formats=["gltf", "usda"])
    tgt = preview.target(tmp_path / "autumn_street.gltf")
    doc = json.loads((tmp_path / "autumn_street.gltf").read_text())
    uris = {b["uri"] for b in doc["buffers"]} | {i["uri"] for i in doc["images"]}
    assert tgt.allowed == frozenset(uris | {"autumn_street.gltf"})
    server = Served(preview.make_server(tgt, port=0))
    try:
        assert all(get(server, "/" + u)[0] == 200 for u in uris)
        assert get(server, "/autumn_street.usda")[0] == 404
    finally:
        server.close()


def test_bad_paths_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        preview.target(tmp_path / "missing.glb")
    with pytest.raises(InputError, match="holds no .glb or .gltf"):
        preview.target(tmp_path)
    (tmp_path / "a.usdc").write_bytes(b"x")
    with pytest.raises(InputError, match="not an export folder, a .glb or a .gltf"):
        preview.target(tmp_path / "a.usdc")
    r = run_cli("preview", str(tmp_path / "missing.glb"), "--no-open")
    assert r.returncode == 2 and "missing.glb: no such file" in r.stderr and "Traceback" not in r.stderr


def test_a_port_in_use_is_named(small):
    folder, _ = small
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        r = run_cli("preview", str(folder), "--port", str(port), "--no-open")
    assert r.returncode == 2, r.stderr
    assert f"--port {port}: 127.0.0.1:{port} is already in use" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_preview_prints_its_url_and_stops_cleanly_on_ctrl_c(small):
    folder, _ = small
    proc = subprocess.Popen([sys.executable, "-m", "leafusd.cli", "preview", str(folder), "--port", "0", "--no-open"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        assert "serving" in line and "http://127.0.0.1:" in line, line + proc.stderr.read()
        address = line.split(" at ")[1].split()[0]
        host, port = address.removeprefix("http://").rstrip("/").split(":")
        conn = http.client.HTTPConnection(host, int(port), timeout=10)
        conn.request("GET", "/")
        assert conn.getresponse().status == 200
        conn.close()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, err
    assert "stopped" in out and "Traceback" not in err


# ---------------------------------------------------------------------------------------------- export --viewer
def test_export_viewer_writes_the_page_and_its_assets(small):
    folder, summary = small
    assert str(folder / "viewer.html") in summary["files"]
    page = (folder / "viewer.html").read_text()
    assert 'content="autumn_street.glb"' in page and "cdn" not in page.lower() and "https://" not in page
    for name in viewer.ASSETS:
        assert (folder / "viewer" / name).read_bytes() == viewer.asset(name).read_bytes(), name


def test_export_viewer_keeps_existing_files_and_the_unity_package_leaves_it_out(tmp_path):
    patterns = jsonio.read(PATTERNS, "leafusd.patterns")
    cfg = scenefile.load_scene(SCENE, leaves=4, duration=0.5)
    (tmp_path / "viewer.html").write_text("mine")
    with pytest.raises(InputError, match="already holds viewer.html"):
        export.export(patterns, cfg, tmp_path, formats=["glb"], viewer=True)
    assert (tmp_path / "viewer.html").read_text() == "mine"
    export.export(patterns, cfg, tmp_path, formats=["glb"], viewer=True, force=True, package="upm")
    assert "importmap" in (tmp_path / "viewer.html").read_text()
    package = tmp_path / "com.leafusd.autumn_street"
    assert package.is_dir() and not any("viewer" in p.name for p in package.rglob("*"))
    with pytest.raises(InputError, match="the viewer plays a .glb or a .gltf") as e:
        export.export(patterns, cfg, tmp_path / "usd", formats=["usda"], viewer=True)
    assert e.value.parameter == "formats"
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "cli"), "--scene", str(SCENE), "--leaves", "4",
                "--duration", "0.5", "--format", "usda", "--viewer")
    assert r.returncode == 2 and "add glb to --format" in r.stderr


@pytest.mark.interop
def test_the_vendored_three_is_the_pinned_npm_package():
    """leafusd/data/viewer/three/ holds unmodified copies of three at tests/interop/package.json's pin."""
    sys.path.insert(0, str(INTEROP))
    try:
        import vendor_three
    finally:
        sys.path.pop(0)
    npm = node_modules() / "three"
    assert json.loads((npm / "package.json").read_text())["version"] == vendor_three.pinned_version() == "0.187.0"
    assert sorted(f"three/{d}" for d in vendor_three.FILES.values()) == sorted(a for a in viewer.ASSETS
                                                                               if a.startswith("three/"))
    for src, dest in vendor_three.FILES.items():
        assert (npm / src).read_bytes() == viewer.asset(f"three/{dest}").read_bytes(), dest


# ---------------------------------------------------------------------------------------------- the server holds up
GIB = 1 << 30


@pytest.fixture
def published(tmp_path):
    """A folder like an export's, with what an export never publishes beside it: a dotfile, a hidden folder, a
    staging folder, a writer's temporary, the lock, and a symlink to a dotfile; and a 1 GiB sparse file."""
    folder = tmp_path / "out"
    (folder / "textures").mkdir(parents=True)
    (folder / "scene.glb").write_bytes(b"glTF-ish")
    (folder / "textures" / "leaf.png").write_bytes(b"\x89PNG")
    with (folder / "big.bin").open("wb") as f:
        f.truncate(GIB)
    for hidden in (".notes", ".hidden/leaf.png", f"{export.STAGING_PREFIX}ab12cd34/scene.glb", ".scene.k2j4h6g8.glb",
                   export.EXPORT_LOCK, "textures/.leaf.png", f"{export.USDZ_SCRATCH_PREFIX}x1y2z3w4/a.usdc"):
        (folder / hidden).parent.mkdir(parents=True, exist_ok=True)
        (folder / hidden).write_text("HIDDEN-5678")
    (folder / "shown.png").symlink_to(folder / ".notes")
    return folder


@pytest.fixture
def serving(published):
    servers = []

    def start(**options) -> Served:
        servers.append(Served(preview.make_server(preview.target(published), port=0, **options)))
        return servers[-1]

    yield start
    for s in servers:
        s.close()


def connect(server: Served) -> socket.socket:
    return socket.create_connection(server.server.server_address[:2], timeout=10)


def exchange(server: Served, data: bytes) -> bytes:
    """What the server replies to these bytes, up to its close."""
    with connect(server) as s:
        s.sendall(data)
        chunks = []
        while chunk := s.recv(65536):
            chunks.append(chunk)
    return b"".join(chunks)


HIDDEN = ["/.notes", "/.hidden/leaf.png", f"/{export.STAGING_PREFIX}ab12cd34/scene.glb", "/.scene.k2j4h6g8.glb",
          f"/{export.EXPORT_LOCK}", "/textures/.leaf.png", f"/{export.USDZ_SCRATCH_PREFIX}x1y2z3w4/a.usdc",
          "/shown.png", "/%2enotes", "/.hidden"]


@pytest.mark.parametrize("raw_path", HIDDEN)
def test_hidden_files_staging_and_temporaries_are_404(serving, raw_path):
    server = serving()
    status, body = get(server, raw_path)
    assert status == 404, (raw_path, status)
    assert b"HIDDEN-5678" not in body
    assert get(server, "/textures/leaf.png") == (200, b"\x89PNG")  # the published file beside it is served


def test_a_folder_plays_its_published_model_not_a_temporary(published):
    (published / ".scene.a1b2c3d4.glb").write_bytes(b"half-written")  # sorts before scene.glb
    assert preview.target(published).model == "scene.glb"
    for name in ("scene.glb", "big.bin"):
        (published / name).unlink()
    with pytest.raises(InputError, match="holds no .glb or .gltf"):
        preview.target(published)


def test_200_idle_connections_hold_no_thread_and_a_get_is_answered_at_once(serving):
    server = serving()
    before = {t.ident for t in threading.enumerate()}
    idle = [connect(server) for _ in range(200)]
    try:
        deadline = time.monotonic() + 5
        while server.server.open_connections < 200 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert server.server.open_connections == 200  # all accepted, none answered
        start = time.monotonic()
        status, body = get(server, "/scene.glb")
        took = time.monotonic() - start
        assert (status, body) == (200, b"glTF-ish")
        assert took < 1.0, took
        # the server's threads were all there before: no new one (earlier tests' threads may end meanwhile)
        assert {t.ident for t in threading.enumerate()} - before == set()
    finally:
        for s in idle:
            s.close()


def test_a_connection_that_does_not_send_its_request_is_closed(serving):
    server = serving(idle_seconds=0.5)
    with connect(server) as silent, connect(server) as partial:
        partial.sendall(b"GET /scene.glb HTTP/1.1\r\nHost: x\r\n")  # a head that never ends
        start = time.monotonic()
        assert silent.recv(100) == b"" and partial.recv(100) == b""
        assert 0.4 <= time.monotonic() - start < 5
    assert server.server.open_connections == 0


def test_an_http_0_9_request_gets_a_reply_and_a_close(serving):
    reply = exchange(serving(), b"GET /\r\n")
    assert reply.startswith(b"HTTP/1.0 505 ") and b"HTTP/0.9 is not served" in reply


def test_past_the_connection_cap_a_new_one_gets_503_at_once(serving):
    server = serving(max_connections=3)
    held = [connect(server) for _ in range(3)]
    try:
        deadline = time.monotonic() + 5
        while server.server.open_connections < 3 and time.monotonic() < deadline:
            time.sleep(0.01)
        start = time.monotonic()
        # the reply comes before the request is sent (a request sent after it would meet a closed socket, a reset)
        with connect(server) as s:
            assert s.recv(100).startswith(b"HTTP/1.0 503 ") and s.recv(100) == b""
        assert time.monotonic() - start < 1.0
    finally:
        for s in held:
            s.close()
    deadline = time.monotonic() + 5
    while server.server.open_connections and time.monotonic() < deadline:  # the closes are seen
        time.sleep(0.01)
    assert get(server, "/scene.glb") == (200, b"glTF-ish")


def test_a_request_head_past_its_limit_gets_431(serving):
    head = b"GET /scene.glb HTTP/1.0\r\nX: "
    reply = exchange(serving(), head + b"a" * (preview.MAX_HEAD + 1 - len(head)))  # one byte more, all read
    assert reply.startswith(b"HTTP/1.0 431 ")


def test_head_of_a_1_gib_file_reads_no_byte_of_it(serving, monkeypatch):
    server = serving()

    def no_read(*args, **kwargs):
        raise AssertionError("HEAD opened the file")

    monkeypatch.setattr(Path, "open", no_read)
    monkeypatch.setattr(Path, "read_bytes", no_read)
    monkeypatch.setattr(socket.socket, "sendfile", no_read)
    host, port = server.server.server_address[:2]
    conn = http.client.HTTPConnection(host, port, timeout=10)
    try:
        conn.request("HEAD", "/big.bin")
        response = conn.getresponse()
        assert (response.status, response.getheader("Content-Length"), response.read()) == (200, str(GIB), b"")
    finally:
        conn.close()


#: Peak resident memory allowed to the preview process below: an interpreter with leafusd.cli imported takes
#: some 40 MB; one copy of the file would be 1 GiB.
SERVER_PEAK_MB = 200


def test_head_and_20_slow_gets_of_a_1_gib_file_stay_in_bounded_memory(published):
    """In a child ``leafusd preview``: a HEAD of the 1 GiB sparse file, and 20 GETs of it at once that read 4 MiB
    each slowly. Its peak RSS stays far below one copy of the file: ``VmHWM``, the peak of the process's own memory
    since it started the interpreter (``wait4``'s maxrss would count the parent's, as the child shared them until
    its exec)."""
    proc = subprocess.Popen([sys.executable, "-m", "leafusd.cli", "preview", str(published), "--port", "0",
                             "--no-open"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = proc.stdout.readline()
        host, port = line.split(" at ")[1].split()[0].removeprefix("http://").rstrip("/").split(":")
        conn = http.client.HTTPConnection(host, int(port), timeout=10)
        conn.request("HEAD", "/big.bin")
        response = conn.getresponse()
        assert (response.status, response.getheader("Content-Length")) == (200, str(GIB))
        conn.close()
        got = []

        def slow_get() -> None:
            with socket.create_connection((host, int(port)), timeout=10) as s:
                s.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 65536)
                s.sendall(b"GET /big.bin HTTP/1.0\r\n\r\n")
                data = bytearray()
                while len(data) < 4 << 20:
                    data += s.recv(65536)
                    time.sleep(0.001)
                got.append(bytes(data))

        readers = [threading.Thread(target=slow_get) for _ in range(20)]
        for t in readers:
            t.start()
        for t in readers:
            t.join(60)
        assert len(got) == 20
        for data in got:
            head, _, body = data.partition(b"\r\n\r\n")
            assert head.startswith(b"HTTP/1.0 200 ") and f"Content-Length: {GIB}".encode() in head
            assert body == bytes(len(body))  # the sparse file's zeros
        status = Path(f"/proc/{proc.pid}/status").read_text()
        peak_mb = int(status.split("VmHWM:")[1].split()[0]) / 1024  # kB
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    print(f"\npreview: peak RSS {peak_mb:.0f} MB serving a HEAD and 20 slow GETs of a 1 GiB file")
    assert proc.returncode == 0, err
    assert peak_mb < SERVER_PEAK_MB


def test_the_limits_page_gives_the_servers_bounds():
    page = (ROOT / "docs" / "limits.md").read_text()
    assert (f"| `leafusd preview` | {preview.THREADS} threads (`preview.THREADS`), {preview.MAX_CONNECTIONS} open "
            f"connections (503 past them), a request's line and headers within {preview.IDLE_SECONDS:g} s of the "
            f"connection's opening (else it is closed) and {preview.MAX_HEAD // 1024} KiB (431) |") in page
