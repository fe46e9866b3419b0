"""Hostile inputs (issue 26): every one gets a clear answer, exit 2 and a message naming the problem, within 10 s;
none is an internal error (exit 3), none hangs, and no user's file is lost."""

from __future__ import annotations

import json
import os
import socket
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"
FEATURES = ROOT / "samples" / "features" / "maple_small.json"
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
USDA = '#usda 1.0\n(\n    subLayers = [@{}@]\n)\n\ndef Xform "World"\n{{\n}}\n'


def cli(*args: str | os.PathLike, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The CLI in a child process that must end within 10 s (a hang fails the test rather than holding the suite)."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-m", "leafusd.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=10, env=env, cwd=cwd)


def refused(r: subprocess.CompletedProcess, *fragments: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    for f in fragments:
        assert f in r.stderr, (f, r.stderr)


# --- 1. a FIFO, socket or device is refused by name before it is opened -------------------------------------------

def _fifo(path: Path) -> Path:
    os.mkfifo(path)  # opening it for reading would wait for a writer for ever
    return path


def _usd_folder(tmp: Path, sublayer: str) -> Path:
    folder = tmp / "usd"
    folder.mkdir(exist_ok=True)
    (folder / "a.usda").write_text(USDA.format(sublayer))
    return folder


def _frames_with_a_fifo(tmp: Path) -> list:
    (tmp / "frames").mkdir()
    _fifo(tmp / "frames" / "frame_0001.png")
    return ["extract", tmp / "frames", "-o", tmp / "f.json"], tmp / "frames" / "frame_0001.png"


def _reference_manifest_fifo(tmp: Path) -> list:
    folder = _usd_folder(tmp, "./b.usda")
    (tmp / "ref").mkdir()
    return ["validate", folder, "--reference", tmp / "ref"], _fifo(tmp / "ref" / "manifest.json")


def _sublayer_fifo(tmp: Path, command: str) -> list:
    if command == "render":  # beside the folder: render --allow-outside follows it
        folder = _usd_folder(tmp, "../sub.usda")
        _fifo(tmp / "sub.usda")
        return ["render", folder / "a.usda", "-o", tmp / "r.mp4", "--allow-outside"], "../sub.usda"
    folder = _usd_folder(tmp, "./layers/sub.usda")  # inside, and not an asset of the folder itself
    (folder / "layers").mkdir()
    _fifo(folder / "layers" / "sub.usda")
    return ["validate", folder], "./layers/sub.usda"


FIFO_CASES = {  # name -> (tmp -> (argv, the path the message names))
    "extract a frame in a folder": _frames_with_a_fifo,
    "extract a video": lambda t: (["extract", _fifo(t / "v.mp4"), "-o", t / "f.json"], t / "v.mp4"),
    "extract --mask": lambda t: (["extract", FEATURES, "--mask", _fifo(t / "m.png"), "-o", t / "f.json"],
                                 t / "m.png"),
    "export the input": lambda t: (["export", _fifo(t / "p.json"), "-o", t / "out"], t / "p.json"),
    "export --scene": lambda t: (["export", PATTERNS, "--scene", _fifo(t / "s.toml"), "-o", t / "out"], t / "s.toml"),
    "plot": lambda t: (["plot", _fifo(t / "p.json"), "-o", t / "p.png"], t / "p.json"),
    "plot --samples": lambda t: (["plot", PATTERNS, "--samples", _fifo(t / "f.json"), "-o", t / "p.png"],
                                 t / "f.json"),
    "compare": lambda t: (["compare", _fifo(t / "f.json"), PATTERNS], t / "f.json"),
    "learn": lambda t: (["learn", _fifo(t / "f.json"), "-o", t / "p.json"], t / "f.json"),
    "preview a .glb": lambda t: (["preview", _fifo(t / "a.glb"), "--no-open", "--port", "0"], t / "a.glb"),
    "preview a .gltf": lambda t: (["preview", _fifo(t / "a.gltf"), "--no-open", "--port", "0"], t / "a.gltf"),
    "validate the folder": lambda t: (["validate", _fifo(t / "out")], t / "out"),
    "validate a reference manifest": _reference_manifest_fifo,
    "validate a sublayer": lambda t: _sublayer_fifo(t, "validate"),
    "render the input": lambda t: (["render", _fifo(t / "a.usda"), "-o", t / "r.mp4"], t / "a.usda"),
    "render --allow-outside a sublayer": lambda t: _sublayer_fifo(t, "render"),
}


@pytest.mark.parametrize("case", list(FIFO_CASES))
def test_a_fifo_is_refused_by_name(tmp_path, case):
    args, named = FIFO_CASES[case](tmp_path)
    refused(cli(*args), str(named), "is a FIFO, not a")


def test_a_socket_and_a_device_are_refused_by_name(tmp_path):
    with socket.socket(socket.AF_UNIX) as s:
        s.bind(str(tmp_path / "s.json"))
        refused(cli("learn", tmp_path / "s.json", "-o", tmp_path / "p.json"), "s.json: is a socket, not a file")
    (tmp_path / "usd").mkdir()
    (tmp_path / "usd" / "x.usdc").symlink_to("/dev/zero")  # USD would mmap the device
    refused(cli("validate", tmp_path / "usd"), "x.usdc: is a character device, not a file")
    refused(cli("render", tmp_path / "usd" / "x.usdc", "-o", tmp_path / "r.mp4", "--allow-outside"),
            "x.usdc: is a character device, not a file")
    refused(cli("export", PATTERNS, "--scene", "/dev/zero", "-o", tmp_path / "out"),
            "/dev/zero: is a character device, not a file")


# --- 2. an export's clean-up removes only what leafusd made -------------------------------------------------------

def test_export_cleans_up_only_its_own_leftovers(tmp_path):
    import tempfile

    from leafusd.export import STAGING_PREFIX

    out = tmp_path / "out"
    out.mkdir()
    users = {".small.notes": "my notes", ".viewer.bak": "an old page", ".small.glb.orig": "a copy",
             ".leafusd-export-mine": "a file of mine", ".small.1234.glb": "not mkstemp's 8 characters"}
    for name, text in users.items():
        (out / name).write_text(text)
    (out / ".usdz-notes").mkdir()  # a user's folder that starts like the .usdz writer's scratch
    (out / ".usdz-notes" / "keep.txt").write_text("kept")
    stale_staging = Path(tempfile.mkdtemp(prefix=STAGING_PREFIX, dir=out))  # a killed export's
    (stale_staging / "small.glb").write_bytes(b"half")
    fd, stale_temp = tempfile.mkstemp(prefix=".small.", suffix=".glb", dir=out)  # a killed writer's (atomic_path)
    os.close(fd)
    r = cli("export", PATTERNS, "-o", out, "--name", "small", "--format", "glb", "--leaves", "2", "--duration",
            "0.2", "--viewer")
    assert r.returncode == 0, r.stderr
    for name, text in users.items():
        assert (out / name).read_text() == text, name
    assert (out / ".usdz-notes" / "keep.txt").read_text() == "kept"
    assert not stale_staging.exists() and not Path(stale_temp).exists()
    assert (out / "small.glb").stat().st_size > 1000 and (out / "viewer.html").is_file()


# --- 3. finite is not enough: each number has a physical range, checked where it enters --------------------------

def _scene(toml: str):
    def build(t: Path) -> list:
        (t / "s.toml").write_text(toml.replace("SPRITE", str(ROOT / "samples" / "sprites" / "maple_00.png")))
        return ["export", PATTERNS, "--scene", t / "s.toml", "-o", t / "out", "--leaves", "2", "--duration", "0.2",
                "--format", "usda"]
    return build


def _patterns(change):
    def build(t: Path) -> list:
        doc = json.loads(PATTERNS.read_text())
        change(doc)
        (t / "p.json").write_text(json.dumps(doc))
        return ["export", t / "p.json", "-o", t / "out", "--leaves", "2", "--duration", "0.2", "--format", "usda"]
    return build


def _video(w: int, h: int, *extra: str):
    def build(t: Path) -> list:
        import cv2

        writer = cv2.VideoWriter(str(t / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30, (w, h))
        for k in range(8):
            writer.write(np.full((h, w, 3), 30 * k, np.uint8))
        writer.release()
        return ["extract", t / "v.avi", "-o", t / "f.json", *extra]
    return build


def _png_claiming(t: Path, name: str, w: int = 65535, h: int = 65535) -> Path:
    """A PNG whose header claims w x h px (a valid header and CRC, then no pixels to speak of)."""
    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    chunk = b"IHDR" + header
    data = b"\x89PNG\r\n\x1a\n" + struct.pack(">I", len(header)) + chunk + struct.pack(">I", zlib.crc32(chunk))
    idat = b"IDAT" + zlib.compress(b"\0" * 64)
    data += struct.pack(">I", len(idat) - 4) + idat + struct.pack(">I", zlib.crc32(idat))
    (t / name).write_bytes(data + b"\0\0\0\0IEND\xaeB`\x82")
    return t / name


def _frames_claiming(t: Path) -> list:
    (t / "frames").mkdir()
    for k in (1, 2):
        _png_claiming(t / "frames", f"frame_{k:04d}.png")
    return ["extract", t / "frames", "-o", t / "f.json"]


def _export(t: Path) -> Path:
    """A small export (2 leaves, 6 frames) as .usda and .gltf: its files are then made hostile."""
    r = cli("export", PATTERNS, "-o", t / "x", "--name", "s", "--leaves", "2", "--duration", "0.2", "--format",
            "gltf,usda")
    assert r.returncode == 0, r.stderr
    return t / "x"


def _gltf(change, out: str = "r.mp4"):
    def build(t: Path) -> list:
        folder = _export(t)
        doc = json.loads((folder / "s.gltf").read_text())
        change(doc, folder)
        (folder / "s.gltf").write_text(json.dumps(doc))
        return ["render", folder / "s.gltf", "-o", t / out]
    return build


def _index_past_the_vertices(doc: dict, folder: Path) -> None:
    view = doc["bufferViews"][doc["accessors"][doc["meshes"][0]["primitives"][0]["indices"]]["bufferView"]]
    data = bytearray((folder / "s.bin").read_bytes())
    data[view["byteOffset"]:view["byteOffset"] + 2] = struct.pack("<H", 65000)
    (folder / "s.bin").write_bytes(bytes(data))


def _huge_camera_matrix(doc: dict, folder: Path) -> None:
    camera = doc["nodes"][1]
    del camera["translation"]
    camera["matrix"] = [1e308] * 16


def _usda(old: str, new: str, out: str = "r.mp4"):
    def build(t: Path) -> list:
        folder = _export(t)
        text = (folder / "s.usda").read_text()
        assert old in text
        (folder / "s.usda").write_text(text.replace(old, new))
        return ["render", folder / "s.usda", "-o", t / out]
    return build


def _preview_gltf(text: str):
    def build(t: Path) -> list:
        (t / "a.gltf").write_text(text)
        return ["preview", t / "a.gltf", "--no-open", "--port", "0"]
    return build


def _learn(*options: str):
    return lambda t: ["learn", FEATURES, "-o", t / "p.json", *options]


def _set(*keys_value):
    *keys, value = keys_value

    def change(doc):
        for k in keys[:-1]:
            doc = doc[k]
        doc[keys[-1]] = value
    return change


SPECIES = '[[species]]\nname = "maple"\nsprite = "SPRITE"\n'
EXTREME_CASES = [  # (name, build(tmp) -> argv, exit code, fragment of the message)
    ("camera height huge", _scene("[camera]\nheight = 1e308\n"), 2, "camera.height: 1e+308 is greater than"),
    ("camera height hugely negative", _scene("[camera]\nheight = -1e308\n"), 2, "camera.height: -1e+308 is less than"),
    ("camera aspect huge", _scene("[camera]\naspect = 1e308\n"), 2, "camera.aspect: 1e+308 is greater than"),
    ("wind velocity huge", _scene("[wind]\nvelocity = [1e308, 0.0]\n"), 2, "wind.velocity[0]: 1e+308 is greater"),
    ("gust velocity huge", _scene("[wind]\ngust_velocity = [0.0, -1e308]\n"), 2, "wind.gust_velocity[1]: -1e+308"),
    ("species size huge", _scene(SPECIES + "size = 1e308\n"), 2, "species[0].size: 1e+308 is greater than"),
    ("species speed huge", _scene(SPECIES + "speed = 1e308\n"), 2, "species[0].speed: 1e+308 is greater than"),
    ("species weight huge", _scene(SPECIES + "weight = 1e308\n"), 2, "species[0].weight: 1e+308 is greater than"),
    ("ground above the camera", _scene("[ground]\nheight = 100\n"), 2,
     "ground.height: 100 m is not below camera.height (1.5 m)"),
    ("rest size tiny", _patterns(_set("rest_size", [1e-300, 1e-300])), 2,
     "rest_size/1: 1e-300 is less than the minimum of 0.01"),
    ("rest size huge", _patterns(_set("rest_size", [1e300, 1e300])), 2,
     "rest_size/1: 1e+300 is greater than the maximum"),
    ("pixel size huge", _patterns(_set("pixel_size", 1e300)), 2, "pixel_size: 1e+300 is greater than"),
    ("pattern id with a lone surrogate", _patterns(lambda d: d["patterns"][0].update(id="a\ud800")), 2,
     "patterns/0/id"),
    ("learn alpha huge", _learn("--alpha", "1e308"), 2, "--alpha"),
    ("learn alpha subnormal", _learn("--alpha", "1e-320"), 2, "--alpha"),
    ("learn networks of 400 digits", _learn("--networks", "9" * 400), 2, "--networks"),
    ("a 1x1 video", _video(1, 1), 2, "v.avi: the frames are 1x1 px"),
    ("a 2x2 video, mog2", _video(2, 2, "--background", "mog2"), 2, "v.avi: the frames are 2x2 px"),
    ("frames claiming 65535x65535", _frames_claiming, 2, "leafusd reads images up to 8192 px a side"),
    ("a mask claiming 65535x65535", lambda t: ["extract", FEATURES, "--mask", _png_claiming(t, "m.png"), "-o",
                                               t / "f.json"], 2, "leafusd reads images up to 8192 px a side"),
    ("glTF accessor count 0", _gltf(lambda d, f: d["accessors"][1].update(count=0)), 2, "accessor 1"),
    ("glTF index past the vertices", _gltf(_index_past_the_vertices), 2, "65000"),
    ("glTF camera matrix of 1e308", _gltf(_huge_camera_matrix), 2, "node 1: its world transform holds values past"),
    ("USD faceVertexIndices out of range",
     _usda("faceVertexIndices = [0, 1, 2, 3]", "faceVertexIndices = [0, 1, 2, 99]"), 2, "faceVertexIndices"),
    ("USD faceVertexCounts that disagree",
     _usda("faceVertexCounts = [4]", "faceVertexCounts = [7]"), 2, "faceVertexCounts"),
    ("timeCodesPerSecond 0 to a GIF", _usda("timeCodesPerSecond = 30", "timeCodesPerSecond = 0", "r.gif"), 2,
     "timeCodesPerSecond"),
    ("timeCodesPerSecond huge to a GIF", _usda("timeCodesPerSecond = 30", "timeCodesPerSecond = 1e300", "r.gif"),
     2, "timeCodesPerSecond"),
    ("preview of a glTF that is an array", _preview_gltf("[1, 2]"), 2, "its JSON is list, not an object"),
    ("preview of a glTF whose buffers is an object", _preview_gltf('{"buffers": {"uri": "a.bin"}}'), 2,
     "buffers is dict, not an array"),
]


@pytest.mark.parametrize(("build", "code", "fragment"), [c[1:] for c in EXTREME_CASES],
                         ids=[c[0] for c in EXTREME_CASES])
def test_an_extreme_value_gets_a_clear_answer(tmp_path, build, code, fragment):
    r = cli(*build(tmp_path))
    assert r.returncode == code, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    assert fragment in r.stderr, (fragment, r.stderr)


# --- 4. validate reads nothing outside the export folder ----------------------------------------------------------

def test_validate_does_not_read_a_layer_outside_the_folder(tmp_path):
    (tmp_path / "secret.usda").write_text("#usda 1.0\nSECRET_TEXT is not USD\n")  # parsed, its text would be quoted
    (tmp_path / "x").mkdir()
    (tmp_path / "x" / "a.usda").write_text('#usda 1.0\n(\n    subLayers = [@../secret.usda@]\n)\n\n'
                                           'def Xform "World" (\n    references = @../secret.usda@\n)\n{\n}\n')
    r = cli("validate", tmp_path / "x")
    assert r.returncode == 1, r.stderr
    assert "SECRET_TEXT" not in r.stdout + r.stderr
    usd = [line for line in r.stdout.splitlines() if line.startswith("FAIL  usd-validation")]
    assert usd and "../secret.usda (it resolves outside" in r.stdout, r.stdout


def test_validate_refuses_an_asset_that_links_outside_the_folder(tmp_path):
    (tmp_path / "x").mkdir()
    (tmp_path / "elsewhere.usda").write_text('#usda 1.0\ndef Xform "World"\n{\n}\n')
    (tmp_path / "x" / "a.usda").symlink_to(tmp_path / "elsewhere.usda")
    refused(cli("validate", tmp_path / "x"), "a.usda: a symlink to", "outside")


def test_the_limits_page_gives_the_codes_ranges():
    from leafusd import learn
    from leafusd.exchange import gltf_read
    from leafusd.extraction.clip import MIN_SIDE
    from leafusd.renderscene import MAX_FPS

    page = (ROOT / "docs" / "limits.md").read_text()
    scene = json.loads((ROOT / "schemas" / "scene.schema.json").read_text())["properties"]
    assert f"at least {MIN_SIDE} px a side (`extraction.clip.MIN_SIDE`)" in page
    assert f"entries within ±{gltf_read.MAX_COORDINATE:.0e} (`gltf_read.MAX_COORDINATE`)".replace("e+0", "e") in page
    assert f"at most {MAX_FPS} (`renderscene.MAX_FPS`)" in page
    assert f"{learn.MIN_ALPHA:g} to 1 (`learn.MIN_ALPHA`)" in page and learn.MAX_COUNT == 10**15
    height = scene["camera"]["properties"]["height"]
    assert f"{height['minimum']:,} to {height['maximum']:,} m, the ground below the camera" in page
    aspect = scene["camera"]["properties"]["aspect"]
    assert f"| {aspect['minimum']:g} to {aspect['maximum']:g} |" in page
