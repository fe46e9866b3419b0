"""Hostile inputs (issue 26): every one gets a clear answer, exit 2 and a message naming the problem, within 10 s;
none is an internal error (exit 3), none hangs, and no user's file is lost."""

from __future__ import annotations

import json
import os
import re
import socket
import struct
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from .stages import instancer, saved

ROOT = Path(__file__).resolve().parents[1]
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"
FEATURES = ROOT / "samples" / "features" / "maple_small.json"
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
USDA = '#usda 1.0\n(\n    subLayers = [@{}@]\n)\n\ndef Xform "World"\n{{\n}}\n'


def cli(*args: str | os.PathLike, cwd: Path | None = None) -> subprocess.CompletedProcess:
    """The CLI in a child process that must end within 10 s (a hang fails the test rather than holding the suite)
    and stay under the memory limit at its peak (:func:`measured`), whatever it answers."""
    from leafusd.memory import MEMORY_LIMIT

    r = measured(*args, cwd=cwd)
    assert r["code"] != "timeout", f"no answer within 10 s: {args}"
    assert r["peak"] < MEMORY_LIMIT, (r["peak"], args)
    return subprocess.CompletedProcess(args, r["code"], r["stdout"], r["stderr"])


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


# --- 5. messages name the real problem, the option, and nothing a terminal would act on ---------------------------

def _export_with(*options: str):
    return lambda t: ["export", PATTERNS, "-o", t / "out", "--leaves", "2", "--duration", "0.2", *options]


def _folder(t: Path, name: str) -> Path:
    (t / name).mkdir()
    return t / name


MESSAGE_CASES = [  # (name, build(tmp) -> argv, exit code, fragment of the message, what it must not say)
    ("learn --sigma subnormal", _learn("--sigma", "1e-320"), 2,
     "--sigma must be from 1e-06 to 1e+15 neurons; got 9.99989e-321", "p.json"),
    ("learn --sigma huge end", _learn("--sigma", "3:1e300"), 2, "--sigma must be from 1e-06 to 1e+15 neurons",
     "p.json"),
    ("extract --input-fps huge", lambda t: ["extract", FEATURES, "-o", t / "f.json", "--input-fps", "1e308"], 2,
     "--input-fps must be above 0 and at most 100,000 fps; got 1e+308", "f.json"),
    ("extract --fps (its old spelling) huge", lambda t: ["extract", FEATURES, "-o", t / "f.json", "--fps", "1e308"],
     2, "--fps must be above 0 and at most 100,000 fps; got 1e+308", "f.json:"),
    ("extract --pixel-size huge", lambda t: ["extract", FEATURES, "-o", t / "f.json", "--pixel-size", "1e308"], 2,
     "--pixel-size must be from 1e-06 to 1 m; got 1e+308", "f.json"),
    ("export --fps huge", _export_with("--fps", "1e308"), 2, "--fps: 1e+308 is greater than the maximum of 1000",
     "command-line overrides"),
    ("export --duration nan", _export_with("--duration", "nan"), 2, "--duration: nan is not a finite number",
     "command-line overrides"),
    ("export --layers 100", _export_with("--layers", "100"), 2, "--layers: 100 is greater than the maximum of 64",
     "command-line overrides"),
    ("export --seed -1", _export_with("--seed", "-1"), 2, "--seed must be a non-negative integer; got -1",
     "command-line overrides"),
    ("synth --seed -1", lambda t: ["synth", "-o", t / "s", "--clips", "1", "--seed", "-1"], 2,
     "--seed must be a non-negative integer; got -1", None),
    ("learn --seed -1", _learn("--seed", "-1"), 2, "--seed must be a non-negative integer; got -1", None),
    ("demo --seed -1", lambda t: ["demo", "-o", t / "d", "--seed", "-1"], 2,
     "--seed must be a non-negative integer; got -1", None),
    ("render -o ''", lambda t: ["render", _export(t) / "s.gltf", "-o", ""], 2,
     "argument -o/--output: an empty path names no file or folder", None),
    ("export -o ''", lambda t: ["export", PATTERNS, "-o", ""], 2,
     "argument -o/--output: an empty path names no file or folder", None),
    ("validate ''", lambda t: ["validate", ""], 2, "argument OUT_DIR: an empty path names no file or folder", None),
    ("render a folder named .glb", lambda t: ["render", _folder(t, "d.glb"), "-o", t / "r.gif"], 2,
     "d.glb: is a folder, not a file", "no such"),
    ("learn a folder", lambda t: ["learn", _folder(t, "d.json"), "-o", t / "p.json"], 2,
     "d.json: is a folder, not a file", None),
    ("plot a folder", lambda t: ["plot", _folder(t, "d.json"), "-o", t / "p.png"], 2,
     "d.json: is a folder, not a file", "format None"),
    ("export --scene a folder", lambda t: ["export", PATTERNS, "--scene", _folder(t, "d.toml"), "-o", t / "o"], 2,
     "d.toml: is a folder, not a file", "Is a directory"),
    ("extract --mask a folder", lambda t: ["extract", FEATURES, "--mask", _folder(t, "m.png"), "-o", t / "f.json"],
     2, "m.png: is a folder, not a file", "no such"),
    ("validate a file", lambda t: ["validate", PATTERNS], 2, "maple.json: is a file, not a folder", None),
    ("validate a missing folder", lambda t: ["validate", t / "nothing"], 2, "nothing: no such folder", None),
    ("glTF node past the nodes", _gltf(lambda d, f: d["scenes"][0].update(nodes=[999])), 2,
     "s.gltf: scene 0: its node 999 is past the file's", "IndexError"),
    ("glTF node index -1", _gltf(lambda d, f: d["scenes"][0].update(nodes=[-1])), 2,
     "s.gltf: scene 0: its node -1 is past the file's", None),
    ("glTF mesh past the meshes", _gltf(lambda d, f: next(n for n in d["nodes"] if "mesh" in n).update(mesh=99)), 2,
     "its mesh 99 is past the file's 1 mesh", "IndexError"),
    ("glTF accessor past the accessors",
     _gltf(lambda d, f: d["meshes"][0]["primitives"][0]["attributes"].update(POSITION=999)), 2,
     "mesh 0 primitive 0: its attribute POSITION 999 is past the file's", "IndexError"),
    ("glTF channel sampler past", _gltf(lambda d, f: d["animations"][0]["channels"][0].update(sampler=999)), 2,
     "animation 0 channel 0: its sampler 999 is past the animation's", "IndexError"),
    ("glTF translation of 2 numbers", _gltf(lambda d, f: d["nodes"][0].update(translation=[1, 2])), 2,
     "node 0: its translation must be 3 numbers", "ValueError"),
    ("glTF accessor type unknown", _gltf(lambda d, f: d["accessors"][0].update(type="VEC9")), 2,
     "accessor 0: type 'VEC9' is none that leafusd reads", "KeyError"),
    ("glTF extras.leafusd a list", _gltf(lambda d, f: d["scenes"][0].update(extras={"leafusd": [1]})), 2,
     "scene 0: extras.leafusd must be an object", "AttributeError"),
    ("glTF node that is a list", _gltf(lambda d, f: d["nodes"].__setitem__(0, [])), 2,
     "s.gltf: not a readable glTF file (a value of the wrong type", "AttributeError"),
]


@pytest.mark.parametrize(("build", "code", "fragment", "absent"), [c[1:] for c in MESSAGE_CASES],
                         ids=[c[0] for c in MESSAGE_CASES])
def test_a_message_names_the_real_problem(tmp_path, build, code, fragment, absent):
    work = _folder(tmp_path, "cwd")  # the current folder: nothing may be written there
    r = cli(*build(tmp_path), cwd=work)
    assert r.returncode == code, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    assert fragment in r.stderr, (fragment, r.stderr)
    assert absent is None or absent not in r.stderr, (absent, r.stderr)
    assert list(work.iterdir()) == []


def test_validate_spells_the_option_as_the_command_line_does(tmp_path):
    (tmp_path / "elsewhere.usda").write_text('#usda 1.0\ndef Xform "World"\n{\n}\n')
    folder = _usd_folder(tmp_path, "../elsewhere.usda")
    r = cli("validate", folder)
    assert r.returncode == 1, r.stderr
    assert "unless allowed (--allow-outside)" in r.stdout and "allow_outside=" not in r.stdout + r.stderr, r.stdout
    link = _folder(tmp_path, "link")
    (link / "a.usda").symlink_to(tmp_path / "elsewhere.usda")
    refused(cli("validate", link), "unless allowed (--allow-outside)")


#: A file name that retitles the terminal's window (OSC 0) and clears its screen (CSI 2J), printed raw.
EVIL = "evil\x1b]0;owned\x07\x1b[2J"


def test_control_characters_in_a_name_are_escaped_in_every_message(tmp_path):
    bad = tmp_path / f"{EVIL}.json"
    bad.write_text("x")
    r = cli("learn", bad, "-o", tmp_path / "p.json")  # an error
    refused(r, "evil\\x1b]0;owned\\x07\\x1b[2J.json: not valid JSON")
    r2 = cli("learn", FEATURES, "-o", tmp_path / "p.json", f"extra{EVIL}")  # the parser's own error
    refused(r2, "unrecognized arguments: extraevil\\x1b]0;owned\\x07")
    frames = _folder(tmp_path, EVIL)  # a frame folder that gives nothing: its rejection names it
    plate = (ROOT / "samples" / "backgrounds" / "autumn_forest.png").read_bytes()
    for k in range(3):
        (frames / f"frame_{k:04d}.png").write_bytes(plate)
    r3 = cli("extract", frames, "-o", tmp_path / "f.json", "--input-fps", "30")
    for out in (r, r2, r3):
        assert "\x1b" not in out.stderr + out.stdout and "\x07" not in out.stderr + out.stdout
    assert "\\x1b]0;owned" in r3.stderr, r3.stderr  # the escaped name is there, shown


def test_printable_escapes_what_a_terminal_acts_on():
    from leafusd.cli.terminal import printable

    assert printable("a\x1b[31mb\x07c\x9bd\x7f") == "a\\x1b[31mb\\x07c\\x9bd\\x7f"
    assert printable("bidi \u202eevil\u2066") == "bidi \\u202eevil\\u2066"
    assert printable("bytes \udcff\udc80") == "bytes \\xff\\x80"  # a name that is no UTF-8 (surrogateescape)
    assert printable("line 1\n\tline 2 é 日本") == "line 1\n\tline 2 é 日本"  # newlines, tabs and text stay


def _sprite_with_a_bad_icc_profile(t: Path) -> Path:
    """A sprite whose iCCP chunk libpng warns of ("libpng warning: iCCP: too short") on its stderr."""
    src = (ROOT / "samples" / "sprites" / "maple_00.png").read_bytes()
    data = b"ICC\x00\x00" + zlib.compress(b"x" * 200)
    chunk = struct.pack(">I", len(data)) + b"iCCP" + data + struct.pack(">I", zlib.crc32(b"iCCP" + data))
    end_of_ihdr = 8 + 8 + 13 + 4
    (t / "sprite.png").write_bytes(src[:end_of_ihdr] + chunk + src[end_of_ihdr:])
    (t / "s.toml").write_text(f"leaves = 2\nduration = 0.2\n{SPECIES}".replace("SPRITE", str(t / "sprite.png")))
    return t / "s.toml"


def test_library_lines_go_to_the_debug_log(tmp_path):
    scene = _sprite_with_a_bad_icc_profile(tmp_path)
    r = cli("export", PATTERNS, "--scene", scene, "-o", tmp_path / "a", "--format", "glb")
    assert r.returncode == 0, r.stderr
    assert r.stderr == ""  # libpng's line is not on the terminal
    r = cli("--debug", "export", PATTERNS, "--scene", scene, "-o", tmp_path / "b", "--format", "glb")
    assert r.returncode == 0 and "leafusd.image: " in r.stderr and "libpng warning: iCCP" in r.stderr, r.stderr


#: The CLI in a child whose ``compare`` command is replaced by one that makes numpy warn, then succeeds.
NOISY = ("import sys\nimport numpy as np\nfrom leafusd import cli\nfrom leafusd.cli import compare\n"
         "compare.run = lambda args: (np.log(np.zeros(1)), 0)[1]  # RuntimeWarning: divide by zero\n"
         "sys.exit(cli.main(sys.argv[1:]))\n")


def test_python_warnings_go_to_the_debug_log():
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    for debug in ([], ["--debug"]):
        r = subprocess.run([sys.executable, "-c", NOISY, *debug, "compare", "a.json", "b.json"], capture_output=True,
                           text=True, timeout=10, env=env)
        assert r.returncode == 0, r.stderr
        if debug:
            assert "py.warnings: " in r.stderr and "RuntimeWarning: divide by zero" in r.stderr, r.stderr
        else:
            assert r.stderr == ""


def test_the_limits_page_gives_the_options_ranges_and_they_are_the_files():
    from leafusd import learn
    from leafusd.extraction import command

    page = (ROOT / "docs" / "limits.md").read_text()
    assert (f"| `learn --sigma`, each end of `A:B` | {learn.MIN_SIGMA:g} to {learn.MAX_SIGMA:g} neurons "
            "(`learn.MIN_SIGMA`, `learn.MAX_SIGMA`)") in page
    low, high = command.PIXEL_SIZE_RANGE
    assert (f"above 0 and at most {command.MAX_CAPTURE_FPS:,} fps (`extraction.command.MAX_CAPTURE_FPS`" in page
            and f"{low:g} to {high:g} m a pixel (`extraction.command.PIXEL_SIZE_RANGE`" in page)
    features = json.loads((ROOT / "schemas" / "features.schema.json").read_text())["properties"]
    patterns = json.loads((ROOT / "schemas" / "patterns.schema.json").read_text())["properties"]
    assert features["fps"]["maximum"] == command.MAX_CAPTURE_FPS
    assert (patterns["pixel_size"]["minimum"], patterns["pixel_size"]["maximum"]) == command.PIXEL_SIZE_RANGE
    assert round(learn.MIN_SIGMA, 6) > 0  # what the patterns file records of it is not 0


def test_the_limits_page_gives_the_codes_bounds():
    """Each bound of section 6, as docs/limits.md gives it, is the code's."""
    from leafusd import renderscene, scene, synth
    from leafusd.exchange import scenefile, usd_read
    from leafusd.extraction import command
    from leafusd.files import image, jsonio
    from leafusd.memory import MEMORY_LIMIT
    from leafusd.synth import params

    page = (ROOT / "docs" / "limits.md").read_text()
    species = json.loads((ROOT / "schemas" / "scene.schema.json").read_text())["properties"]["species"]
    assert f"| a scene's `species` | {species['maxItems']} " in page
    assert "512 B a frame: `scene.BYTES_PER_FRAME`" in page and scene.BYTES_PER_FRAME == 512
    assert f"| `synth --fps` | {params.MIN_FPS:g} to {params.MAX_FPS:g} (`synth.params.MAX_FPS`" in page
    clip = synth.command.CLIP_RECORD_BYTES
    assert f"{clip // 2**10} KiB a clip (`CLIP_RECORD_BYTES`" in page and f"at most {MEMORY_LIMIT // clip:,} |" in page
    assert (f"{jsonio.READ_BASE_BYTES // 2**20} MiB + {jsonio.READ_BYTES_PER_BYTE} B a byte + "
            f"{jsonio.READ_BYTES_PER_VALUE} B a value + {jsonio.READ_BYTES_PER_CONTAINER} B an array or object") in page
    toml = scenefile.TOML_BYTES_PER_BYTE
    assert f"{toml} B a byte (`scenefile.TOML_BYTES_PER_BYTE`" in page
    assert f"at most {MEMORY_LIMIT // toml // 2**20} MiB, refused by its size" in page
    assert "1 KiB a card (`renderscene.CARD_OBJECT_BYTES`)" in page and renderscene.CARD_OBJECT_BYTES == 1024
    assert f"{usd_read.FRAME_BYTES // 1024} KiB a time code (`usd_read.FRAME_BYTES`" in page
    assert f"{usd_read.INSTANCE_BYTES_PER_FRAME} B a PointInstancer instance and frame" in page
    assert f"| {renderscene.MAX_CARDS:,} (`renderscene.MAX_CARDS`" in page
    assert f"| {renderscene.MAX_TRIANGLES:,} (`renderscene.MAX_TRIANGLES`)" in page
    per_frame_pixel = 3 + command.EXTRACT_BYTES_PER_FRAME_PIXEL
    assert (f"{image.MAX_SIDE} px a side, and what extracting them holds against the 2 GB "
            f"(`extraction.command.clip_memory`: {per_frame_pixel} B a frame pixel, the decoded frames' 3 included, "
            f"{command.EXTRACT_BYTES_PER_PIXEL} B a pixel of one frame and {command.EXTRACT_BASE_BYTES // 2**20} MiB"
            ) in page


# --- 6. memory and time bounded by what is asked: refused with the figure before the work ------------------------

#: Runs the CLI given as its arguments in a child of its own, ends it after 10 s, and prints what it did as JSON,
#: with the peak RSS of the child (RUSAGE_CHILDREN: this wrapper has no other child). The child's data segment is
#: capped (RLIMIT_DATA) above the limit, so that a runaway fails with MemoryError instead of taking the machine.
MEASURED = r"""
import json, resource, subprocess, sys
def cap():
    resource.setrlimit(resource.RLIMIT_DATA, (4 * 2**30, 4 * 2**30))
try:
    r = subprocess.run(sys.argv[1:], capture_output=True, text=True, timeout=10, preexec_fn=cap)
    code, out, err = r.returncode, r.stdout, r.stderr
except subprocess.TimeoutExpired:
    code, out, err = "timeout", "", ""
print(json.dumps({"code": code, "stdout": out, "stderr": err,
                  "peak": resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024}))
"""


def measured(*args: str | os.PathLike, cwd: Path | None = None) -> dict:
    """The CLI's exit code, output and peak memory (bytes), run in a child that must end within 10 s."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", MEASURED, sys.executable, "-m", "leafusd.cli", *map(str, args)],
                       capture_output=True, text=True, timeout=60, env=env, cwd=cwd)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def _snapshot(folder: Path, output: Path) -> dict:
    """Every path under ``folder`` but ``output`` and what is in it: its size and modification time."""
    return {p: (p.stat().st_size, p.stat().st_mtime_ns) for p in folder.rglob("*")
            if p != output and output not in p.parents}


def _sparse(path: Path, size: int = 3 * 2**30) -> Path:
    with open(path, "wb") as f:  # a regular file of 3 GB that takes no disk
        f.truncate(size)
    return path


CARD = ('def Mesh "card"\n{{\n    point3f[] points = [(0,0,0), (1,0,0), (1,1,0), (0,1,0)]\n'
        '    int[] faceVertexCounts = [4]\n    int[] faceVertexIndices = [0, 1, 2, 3]\n}}\n')


def _long_stage(t: Path) -> Path:
    (t / "x").mkdir()
    (t / "x" / "s.usda").write_text("#usda 1.0\n(\n    startTimeCode = 0\n    endTimeCode = 3599999\n)\n"
                                    + CARD.format())
    return t / "x" / "s.usda"


def _usdc(t: Path, build) -> Path:
    (t / "x").mkdir(parents=True)
    return saved(t / "x" / "s.usdc", build)


def _instancer(stage, count: int = 250_000) -> None:
    instancer(stage, count)


def _mesh(stage, *, triangles: int = 0, polygon: int = 0) -> None:
    """A mesh of ``triangles`` triangles over 4 points (79 KB for 10M in a .usdc), or one face of ``polygon``
    corners."""
    from pxr import UsdGeom, Vt

    mesh = UsdGeom.Mesh.Define(stage, "/World/card")
    corners = polygon or 3 * triangles
    mesh.GetPointsAttr().Set(Vt.Vec3fArray.FromNumpy(np.zeros((max(4, polygon), 3), np.float32)))
    mesh.GetFaceVertexCountsAttr().Set(Vt.IntArray.FromNumpy(np.array([polygon], np.int32) if polygon
                                                             else np.full(triangles, 3, np.int32)))
    mesh.GetFaceVertexIndicesAttr().Set(Vt.IntArray.FromNumpy(np.arange(corners, dtype=np.int32) % max(4, polygon)))


def _frames_folder(t: Path, count: int = 40, side: int = 4096) -> Path:
    import cv2

    (t / "frames").mkdir()
    cv2.imwrite(str(t / "frames" / "frame_0001.png"), np.zeros((side, side, 3), np.uint8))
    data = (t / "frames" / "frame_0001.png").read_bytes()
    for k in range(2, count + 1):
        (t / "frames" / f"frame_{k:04d}.png").write_bytes(data)
    return t / "frames"


def _mjpeg(t: Path, width: int, height: int, frames: int = 2) -> Path:
    import cv2

    writer = cv2.VideoWriter(str(t / "v.avi"), cv2.VideoWriter_fourcc(*"MJPG"), 30, (width, height))
    for k in range(frames):
        writer.write(np.full((height, width, 3), 40 * k, np.uint8))
    writer.release()
    return t / "v.avi"


def _nodes(t: Path, count: int = 250_000) -> Path:
    doc = {"asset": {"version": "2.0"}, "scene": 0, "scenes": [{"nodes": list(range(count))}], "nodes": [{}] * count}
    (t / "n.gltf").write_text(json.dumps(doc))
    return t / "n.gltf"


def _manifest(t: Path, frames: int = 100_000) -> Path:
    (t / "x").mkdir()
    (t / "x" / "s.usda").write_text("#usda 1.0\n(\n    startTimeCode = 0\n    endTimeCode = 5\n)\n" + CARD.format())
    (t / "ref").mkdir()
    (t / "ref" / "manifest.json").write_text(json.dumps({
        "format": "leafusd.reference", "version": 1, "name": "s", "source": "s.usda", "size": [16, 16],
        "frames": [k % 6 for k in range(frames)], "files": [f"f{k}.png" for k in range(frames)]}))
    return t / "x"


def _features_of_empty_arrays(t: Path) -> Path:
    """30 MB of JSON that the parser would make 10 million lists of (560 MB, and the checks after)."""
    (t / "f.json").write_bytes(b'{"format": "leafusd.features", "sequences": [' + b"[]," * 10_000_000 + b"[]]}")
    return t / "f.json"


SPECIES_MANY = "".join(f'[[species]]\nname = "s{k}"\nsprite = "{ROOT}/samples/sprites/maple_00.png"\n'
                       for k in range(10_000))
GB = "would take about"  # with the figure, and "more than the 2 GB leafusd allows"
BOUND_CASES = [  # (name, build(tmp) -> (argv, the output), exit code, fragment of the message)
    ("learn a 3 GB regular file", lambda t: (["learn", _sparse(t / "f.json"), "-o", t / "p.json"], t / "p.json"), 2,
     "f.json: reading its 3,221,225,472 bytes would take about 12.1 GB, more than the 2 GB leafusd allows"),
    ("export a 3 GB patterns file", lambda t: (["export", _sparse(t / "p.json"), "-o", t / "out"], t / "out"), 2,
     "p.json: reading its 3,221,225,472 bytes " + GB),
    ("export --scene a 3 GB scene", lambda t: (["export", PATTERNS, "--scene", _sparse(t / "s.toml"), "-o",
                                                t / "out"], t / "out"), 2, "s.toml: reading its 3,221,225,472 bytes"),
    ("learn 10 million empty arrays", lambda t: (["learn", _features_of_empty_arrays(t), "-o", t / "p.json"],
                                                 t / "p.json"), 2,
     "10,000,002 values in 10,000,003 arrays and objects would take about 2.8 GB"),
    ("synth --clips 1e9", lambda t: (["synth", "-o", t / "s", "--clips", "1000000000"], t / "s"), 2,
     "1000000000 clips would take about 61035.2 GB"),
    ("synth --fps 1e308", lambda t: (["synth", "-o", t / "s", "--fps", "1e308"], t / "s"), 2,
     "--fps must be at most 1000"),
    ("extract frames over 8192 px a side", lambda t: (["extract", _mjpeg(t, 8200, 16), "-o", t / "f.json"],
                                                      t / "f.json"), 2, "the frames are 8200x16 px"),
    ("extract 40 frames of 4096x4096", lambda t: (["extract", _frames_folder(t), "-o", t / "f.json"], t / "f.json"),
     2, "frames: 40 frames of 4096x4096 would take about 3.2 GB"),
    ("render endTimeCode 3599999", lambda t: (["render", _long_stage(t), "-o", t / "r.mp4"], t / "r.mp4"), 2,
     "s.usda: 3,600,000 frames would take about 10.3 GB"),
    ("validate endTimeCode 3599999", lambda t: (["validate", _long_stage(t).parent], t / "none"), 1,
     "s.usda: 3,600,000 frames would take about 10.3 GB"),
    ("render 250,000 instances", lambda t: (["render", _usdc(t, _instancer), "-o", t / "r.mp4"], t / "r.mp4"), 2,
     "the stage holds 250,000 cards; leafusd reads at most 200,000"),
    ("validate 250,000 instances", lambda t: (["validate", _usdc(t, _instancer).parent], t / "none"), 1,
     "the stage holds 250,000 cards"),
    ("render a mesh of 1M triangles", lambda t: (["render", _usdc(t, lambda s: _mesh(s, triangles=1_000_000)),
                                                  "-o", t / "r.mp4"], t / "r.mp4"), 2,
     "/World/card: the stage's cards hold 1,000,000 triangles so far; leafusd draws at most 100,000"),
    ("render a 500,000-vertex polygon", lambda t: (["render", _usdc(t, lambda s: _mesh(s, polygon=500_000)), "-o",
                                                    t / "r.mp4"], t / "r.mp4"), 2, "hold 499,998 triangles so far"),
    ("render 250,000 glTF nodes", lambda t: (["render", _nodes(t), "-o", t / "r.mp4"], t / "r.mp4"), 2,
     "n.gltf: the glTF file holds 250,000 nodes; leafusd reads at most 200,000"),
    ("export 10,000 species", lambda t: (["export", PATTERNS, "--scene", _scene_file(t, SPECIES_MANY), "-o",
                                          t / "out"], t / "out"), 2,
     "species: 10,000 entries; a scene has at most 100"),
    ("export a 3.6M-frame scene", lambda t: (["export", PATTERNS, "-o", t / "out", "--leaves", "1", "--fps", "1000",
                                              "--duration", "3600"], t / "out"), 2,
     "--leaves: 1 leaves over 3600000 frames would take about 2.7 GB"),
    ("validate a 100,000-frame reference", lambda t: (["validate", _manifest(t), "--reference", t / "ref"],
                                                      t / "none"), 1, "lists frame 0 more than once, of 100,000"),
]


def _scene_file(t: Path, text: str) -> Path:
    (t / "s.toml").write_text(text)
    return t / "s.toml"


SLOW_BOUNDS = {"export a 3 GB patterns file", "export 10,000 species", "export a 3.6M-frame scene"}  # 3-5 s each


@pytest.mark.parametrize(("build", "code", "fragment"), [
    pytest.param(*c[1:], id=c[0], marks=[pytest.mark.slow] if c[0] in SLOW_BOUNDS else []) for c in BOUND_CASES])
def test_a_hostile_size_is_refused_with_the_figure_within_the_memory_limit(tmp_path, build, code, fragment):
    from leafusd.memory import MEMORY_LIMIT

    args, output = build(tmp_path)
    before = _snapshot(tmp_path, output)
    r = measured(*args)
    assert r["code"] == code, (r["code"], r["stderr"])  # "timeout" past 10 s
    said = r["stderr"] + r["stdout"]
    assert "Traceback" not in said and "internal error" not in said, said
    assert fragment in said, (fragment, said)
    assert r["peak"] < MEMORY_LIMIT, r["peak"]
    assert _snapshot(tmp_path, output) == before  # nothing changed beside the output
    assert not output.exists() or not any(output.iterdir())


TEXT = st.text(st.characters(blacklist_categories=("Cs",)))  # no lone surrogate: leafusd refuses those


def _json_values():
    leaves = (st.none() | st.booleans() | st.integers(-2**63, 2**63 - 1)
              | st.floats(allow_nan=False, allow_infinity=False) | TEXT)
    return st.recursive(leaves, lambda inner: st.lists(inner, max_size=5) | st.dictionaries(TEXT, inner, max_size=5),
                        max_leaves=40)


def _census(doc) -> tuple[int, int]:
    """The values that are no array or object, and the arrays and objects, of a parsed document."""
    if isinstance(doc, list | dict):
        inner = [_census(v) for v in (doc.values() if isinstance(doc, dict) else doc)]
        return sum(v for v, _ in inner), 1 + sum(c for _, c in inner)
    return 1, 0


@settings(derandomize=True, database=None, max_examples=100, deadline=None)
@given(doc=st.dictionaries(TEXT, _json_values(), max_size=5))
def test_the_reading_estimate_counts_at_least_what_the_parser_builds(doc):
    """What :func:`jsonio.refuse_over_reading` counts in the bytes (commas, brackets) bounds the values and the
    arrays and objects that the parser then builds, whatever the document, so the estimate holds for each."""
    from leafusd.files import jsonio

    data = jsonio.dumps(doc).encode()
    values, containers = _census(jsonio.loads(data, source="doc.json"))
    assert data.count(b",") + 1 >= values and data.count(b"[") + data.count(b"{") >= containers
    assert jsonio.reading_memory(len(data), values=values, containers=containers) <= jsonio.reading_memory(
        len(data), values=data.count(b",") + 1, containers=data.count(b"[") + data.count(b"{"))


def test_extraction_counts_each_worker_that_holds_a_clip(tmp_path):
    """Each of extract's worker processes may hold a clip as large at once: two take twice one's memory, and a
    clip that one process may hold is refused to two, naming them."""
    from leafusd.errors import InputError
    from leafusd.extraction.command import clip_memory
    from leafusd.files import video
    from leafusd.memory import total

    one, two = total(clip_memory(85, (1920, 1680))), total(clip_memory(85, (1920, 1680), processes=2))
    assert two == 2 * one and one < 2**31 < two
    video.refuse_oversized_clip("a.avi", 85, (1920, 1680), clip_memory)
    with pytest.raises(InputError, match=r"^b\.avi: 85 frames of 1920x1680 would take about 2\.4 GB \(the decoded "
                                         r"frames on 2 processes 1\.5 GB"):
        video.refuse_oversized_clip("b.avi", 85, (1920, 1680), lambda f, s: clip_memory(f, s, processes=2))


def test_extract_runs_as_many_workers_as_the_largest_clip_lets(monkeypatch):
    """Two clips that one process holds but two do not are extracted one at a time, not refused: the default
    --jobs is a wish for speed, and the features do not depend on it."""
    from leafusd.extraction import command
    from leafusd.files import video

    paths = [Path("a.mp4"), Path("b.mp4"), Path("c.mp4")]
    sizes = {"a.mp4": (85, (1920, 1680)), "b.mp4": (10, (480, 420)), "c.mp4": None}
    monkeypatch.setattr(video, "declared_clip", lambda p: sizes[Path(p).name])
    assert command._processes_that_fit(paths, 2) == 1  # 1.2 GB on one, 2.4 GB on two
    sizes["a.mp4"] = (85, (480, 420))
    assert command._processes_that_fit(paths, 8) == 3  # as many as there are clips
    assert command._processes_that_fit(paths[:1], 8) == 1


def test_a_clip_declares_its_frames_and_size_without_decoding(tmp_path):
    from leafusd.files import image, video

    clip = sorted((ROOT / "tests" / "data" / "cycles").rglob("*.mp4"))[0]
    frames, size = video.declared_clip(clip)
    decoded = video.read_clip(clip)
    assert (frames, size) == (len(decoded.frames), decoded.frames.shape[2:0:-1])
    folder = tmp_path / "frames"
    folder.mkdir()
    for k in range(3):
        image.write_png(folder / f"f_{k:03d}.png", np.zeros((6, 10, 3), np.uint8))
    assert video.declared_clip(folder) == (3, (10, 6))
    (folder / "a.png").mkdir()  # a folder named like a frame is not one: the first file's header still tells
    assert video.declared_clip(folder) == (3, (10, 6))
    (tmp_path / "x.mp4").write_bytes(b"not a video")
    assert video.declared_clip(tmp_path / "x.mp4") is None and video.declared_clip(tmp_path / "none") is None


def test_the_imageio_fallback_reads_frame_by_frame_within_the_estimate(tmp_path, monkeypatch):
    """What OpenCV cannot decode goes to imageio, which gets the same estimate as it reads (its header may declare
    no frame count): a clip under it is read whole, one over it refused with the figure, a single image is no clip."""
    import imageio.v3 as iio

    from leafusd.errors import InputError
    from leafusd.files import image, video
    from leafusd.memory import Need

    rng = np.random.default_rng(3)
    frames = rng.integers(0, 255, (5, 8, 12, 3), dtype=np.uint8)
    iio.imwrite(tmp_path / "a.gif", frames, loop=0)
    clip = video._read_with_imageio(tmp_path / "a.gif")
    assert clip.frames.shape == (5, 8, 12, 3)
    decoded = []
    imiter = iio.imiter
    monkeypatch.setattr(iio, "imiter", lambda p: (decoded.append(f) or f for f in imiter(p)))

    def needs(n, size):
        return [Need("the frames", n * 3 * 2**29, "frames")]  # 1.5 GiB a frame: 2 already pass the limit

    with pytest.raises(InputError, match=r"a\.gif: 2 frames of 12x8 would take about 3\.0 GB.*"
                                         r"holds at most 1 frame at once;"):
        video._read_with_imageio(tmp_path / "a.gif", needs)
    assert len(decoded) == 1  # refused at the first frame, before the rest were decoded
    image.write_png(tmp_path / "one.png", frames[0])
    assert video._read_with_imageio(tmp_path / "one.png") is None


def test_a_4k_clip_too_long_to_hold_is_told_how_many_frames_fit_at_half_its_size():
    """A phone's 4K clip of a whole fall is refused with the two remedies and their figures: the frames that fit
    at its size, and at half its size with the ffmpeg filter that halves it (each figure the largest that fits)."""
    from leafusd.errors import InputError
    from leafusd.extraction.command import clip_memory
    from leafusd.files import video
    from leafusd.memory import fits

    with pytest.raises(InputError) as e:
        video.refuse_oversized_clip("k4.mp4", 90, (3840, 2160), clip_memory)
    found = re.search(r"at 3840x2160 leafusd holds at most (\d+) frames at once; cut the clip into shorter ones, "
                      r"or scale it down \(ffmpeg -i IN -vf scale=iw/2:-2 OUT\): at 1920x1080, ([\d,]+) frames fit$",
                      str(e.value))
    assert found, str(e.value)
    most, at_half = int(found[1]), int(found[2].replace(",", ""))
    assert fits(clip_memory(most, (3840, 2160))) and not fits(clip_memory(most + 1, (3840, 2160)))
    assert fits(clip_memory(at_half, (1920, 1080))) and not fits(clip_memory(at_half + 1, (1920, 1080)))
    assert at_half >= 90 > most  # the clip fits once halved


def test_quads_are_not_counted_as_triangles(tmp_path):
    """The compositor warps a quad whole: 51,000 quad instances (102,000 triangles, were each drawn by triangle)
    read, while a mesh of as many triangles is refused."""
    from leafusd import render
    from leafusd.errors import InputError

    scene = render.read_scene(_usdc(tmp_path / "q", lambda s: _instancer(s, 51_000)))
    assert len(scene.cards) == 51_000 and all(c.quad for c in scene.cards[:10])
    with pytest.raises(InputError, match="the stage's cards hold 102,000 triangles so far; leafusd draws at most"):
        render.read_scene(_usdc(tmp_path / "t", lambda s: _mesh(s, triangles=102_000)))
