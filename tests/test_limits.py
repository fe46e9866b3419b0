"""Resources bounded by the output asked for, not by what a file claims (issue 16): each documented limit refuses
the input up front, with the figure, and exit 2."""

from __future__ import annotations

import json
import re
import shutil
import struct
import time
import zlib
from pathlib import Path

import pytest

from leafusd import export, render, scene, synth
from leafusd.errors import InputError
from leafusd.exchange import scenefile
from leafusd.files import image, jsonio
from leafusd.records import check_patterns
from leafusd.renderscene import MAX_FRAMES

from .conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"


def png_header(path: Path, width: int, height: int) -> Path:
    """A PNG whose header claims ``width`` x ``height`` (its pixels are never there): a decompression bomb's
    first bytes."""
    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 6, 0, 0, 0)
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"\0" * 64))
                     + chunk(b"IEND", b""))
    return path


@pytest.mark.parametrize("size", [(20000, 20000), (8193, 16), (16, 100000)])
def test_an_image_over_the_side_limit_is_refused_before_decoding(tmp_path, size):
    bomb = png_header(tmp_path / "bomb.png", *size)
    t = time.monotonic()
    with pytest.raises(InputError, match=r"bomb\.png: the image is .* up to 8192 px") as e:
        image.read_rgba(bomb)
    assert f"{size[0]}x{size[1]} px" in str(e.value) or f"{size[0] * size[1]} pixels" in str(e.value)
    with pytest.raises(InputError, match="up to 8192 px"):
        image.decode_rgba(bomb.read_bytes(), "embedded")
    assert time.monotonic() - t < 2.0  # refused from the header, not after decoding


def test_a_scene_whose_sprite_is_a_bomb_is_refused(tmp_path):
    bomb = png_header(tmp_path / "huge.png", 20000, 20000)
    (tmp_path / "s.toml").write_text(f'[[species]]\nname = "x"\nsprite = "{bomb}"\n')
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "out"), "--scene", str(tmp_path / "s.toml"))
    assert r.returncode == 2 and "huge.png: the image is too large" in r.stderr and "8192 px" in r.stderr


@pytest.mark.parametrize("gusts", [101, 1_000_000_000])
def test_gusts_are_at_most_100(tmp_path, gusts):
    (tmp_path / "s.toml").write_text(f"[wind]\ngusts = {gusts}\n")
    with pytest.raises(InputError, match="wind.gusts"):
        scenefile.load_scene(tmp_path / "s.toml")


@pytest.mark.parametrize("size", [(20000, 20000), (4098, 420), (480, 8192)])
def test_synth_frames_are_at_most_4096_px(tmp_path, size):
    with pytest.raises(InputError, match=rf"^size must be at most 4096x4096 px; got {size[0]}x{size[1]}"):
        synth.synthesize(tmp_path / "f", clips=1, size=size)
    assert not (tmp_path / "f").exists()
    r = run_cli("synth", "-o", str(tmp_path / "g"), "--size", f"{size[0]}x{size[1]}")
    assert r.returncode == 2 and not (tmp_path / "g").exists()
    # the CLI's own parse takes any side up to 16384 px; synth's limit speaks past that
    assert ("--size must be at most 4096x4096" if max(size) <= 16384 else "argument --size") in r.stderr


@pytest.mark.parametrize(("leaves", "duration"), [(100000, 60), (1000000, 1), (20000, 600)])
def test_a_scene_over_the_memory_budget_is_refused_with_the_figure(tmp_path, leaves, duration):
    cfg = scenefile.load_scene(SCENE, leaves=leaves, duration=duration)
    with pytest.raises(InputError, match=r"^leaves: .* would take about [\d.]+ GB, more than the 2 GB"):
        scene.build_tracks(jsonio.read(PATTERNS, "leafusd.patterns"), cfg)
    t = time.monotonic()
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "out"), "--scene", str(SCENE), "--leaves", str(leaves),
                "--duration", str(duration))
    assert r.returncode == 2 and "--leaves: " in r.stderr and "GB" in r.stderr and time.monotonic() - t < 30


def stage(path: Path, start: float, end: float) -> Path:
    path.write_text(f'#usda 1.0\n(\n    startTimeCode = {start}\n    endTimeCode = {end}\n)\n'
                    'def Mesh "card" {\n point3f[] points = [(0,0,0), (1,0,0), (1,1,0), (0,1,0)]\n'
                    ' int[] faceVertexCounts = [4]\n int[] faceVertexIndices = [0, 1, 2, 3]\n}\n')
    return path


@pytest.mark.parametrize(("start", "end", "message"), [
    (0, 1e9, f"claims 1000000001 frames; leafusd reads 1 to {MAX_FRAMES}"),
    (0, 3600 * 1000 + 5, "claims 3600006 frames"),
    (10, 5, "the end must not come before the start"),
    (-1e12, 0, "claims"),
])
def test_a_stage_that_claims_too_many_frames_is_refused(tmp_path, start, end, message):
    with pytest.raises(InputError, match=message):
        render.read_scene(stage(tmp_path / "s.usda", start, end))


@pytest.mark.parametrize("frames", [1_000_000_000, MAX_FRAMES + 1, -5])
def test_a_gltf_that_claims_too_many_frames_is_refused(tmp_path, frames):
    src = tmp_path / "src"
    r = run_cli("export", str(PATTERNS), "-o", str(src), "--leaves", "2", "--duration", "0.2", "--format", "gltf",
                "--quiet")
    assert r.returncode == 0, r.stderr
    doc = json.loads((src / "leaffall.gltf").read_text())
    doc["scenes"][0]["extras"]["leafusd"]["frames"] = frames
    (src / "big.gltf").write_text(json.dumps(doc))
    t = time.monotonic()
    with pytest.raises(InputError, match=rf"big\.gltf: the glTF file claims {frames} frames"):
        render.read_scene(src / "big.gltf")
    assert time.monotonic() - t < 5


@pytest.mark.parametrize(("options", "figure"), [
    (["--neurons", "100000000"], "50 networks of 100000000 neurons over 10000 steps would take about"),
    (["--networks", "100000000"], "100000000 networks of 70 neurons over 10000 steps would take about"),
    (["--steps", "100000000000"], "50 networks of 70 neurons over 100000000000 steps would take about"),
    (["--networks", "20000", "--steps", "4000"], "20000 networks of 70 neurons over 4000 steps would take about"),
])
def test_learning_that_would_pass_the_memory_budget_is_refused_up_front(tmp_path, options, figure):
    out = tmp_path / "p.json"
    r = run_cli("learn", str(ROOT / "samples" / "features" / "maple_small.json"), "-o", str(out), *options)
    assert r.returncode == 2 and figure in r.stderr and "more than the 2 GB leafusd allows" in r.stderr, r.stderr
    assert "--networks, neurons or steps" not in r.stderr and "use fewer networks, neurons or steps" in r.stderr
    assert not out.exists()
# ---------------------------------------------------------------------------------------------- found by test_fuzz.py
@pytest.mark.parametrize(("frames", "message"), [
    ("1e400", "scenes[0].extras.leafusd.frames is inf; it must be a whole number of frames"),  # int(inf) raised
    ("2.5", "scenes[0].extras.leafusd.frames is 2.5; it must be a whole number of frames"),
    ('"9"', "scenes[0].extras.leafusd.frames is '9'; it must be a whole number of frames"),
    ("true", "scenes[0].extras.leafusd.frames is True; it must be a whole number of frames"),
    # within MAX_FRAMES and the 2 GB budget, but past the keys: ~1.8 GB of repeated matrices for a 13 kB file
    ("500000", "scenes[0].extras.leafusd.frames claims 500000 frames, but its animation's keys end at frame 8 "
               "(0.266667 s at 30 fps)"),
    ("10", "scenes[0].extras.leafusd.frames claims 10 frames, but its animation's keys end at frame 8"),
])
def test_a_gltf_claims_no_more_frames_than_its_keys_reach(small_export, tmp_path, frames, message):
    folder = tmp_path / "export"
    shutil.copytree(small_export, folder)
    doc = json.loads((folder / "autumn_street.gltf").read_text())
    doc["scenes"][0]["extras"]["leafusd"]["frames"] = "zzFRAMESzz"
    (folder / "big.gltf").write_text(json.dumps(doc).replace('"zzFRAMESzz"', frames))
    t = time.monotonic()
    with pytest.raises(InputError, match=re.escape(f"{folder / 'big.gltf'}: {message}")):
        render.read_scene(folder / "big.gltf")
    assert time.monotonic() - t < 5


def test_a_gltf_may_claim_fewer_frames_than_its_keys_reach(small_export, tmp_path):
    folder = tmp_path / "export"
    shutil.copytree(small_export, folder)
    assert render.read_scene(folder / "autumn_street.gltf").frames == 9
    doc = json.loads((folder / "autumn_street.gltf").read_text())
    for claim, frames in ((5, 5), (None, 9), (0, 9), (9, 9)):
        doc["scenes"][0]["extras"]["leafusd"]["frames"] = claim
        (folder / "f.gltf").write_text(json.dumps(doc))
        assert render.read_scene(folder / "f.gltf").frames == frames


@pytest.mark.parametrize("count", [2**34, 30_000_000, 21_649])
def test_an_accessor_of_zeros_claims_no_more_elements_than_the_file_has_bytes(small_export, tmp_path, count):
    """An accessor without a bufferView is zeros: 2**34 of them was a MemoryError, 30 million 720 MB."""
    folder = tmp_path / "export"
    shutil.copytree(small_export, folder)
    doc = json.loads((folder / "autumn_street.gltf").read_text())
    doc["accessors"][1].pop("bufferView")
    doc["accessors"][1]["count"] = count
    bad = folder / "zeros.gltf"
    bad.write_text(json.dumps(doc))
    size = bad.stat().st_size
    assert count > size
    with pytest.raises(InputError, match=re.escape(f"{bad}: accessor 1 claims {count} elements of zeros (it has no "
                                                   f"bufferView), more than the file's {size} bytes")):
        render.read_scene(bad)
    doc["accessors"][1]["count"] = 4  # as many as the card's corners: it reads, the card flat at the origin
    bad.write_text(json.dumps(doc))
    assert len(render.read_scene(bad).cards) == 7


@pytest.mark.parametrize(("edit", "message"), [
    # paced to 4e18 capture frames: np.arange raised ValueError or MemoryError in build_tracks (the fuzzing's example)
    (lambda d: d["patterns"][3].__setitem__("frames_per_neuron", 5.8570096333485496e16),
     f"pattern_0003: 70 neurons at frames_per_neuron 5.85701e+16 span {69 * 5.8570096333485496e16:.6g} capture "
     "frames; leafusd plays patterns of up to 10000 (10 s at 1000 fps)"),
    (lambda d: d["patterns"][0].__setitem__("frames_per_neuron", 145.0),
     "pattern_0000: 70 neurons at frames_per_neuron 145 span 10005 capture frames; leafusd plays patterns of up "
     "to 10000"),
    (lambda d: d["patterns"][7].__setitem__("frames_per_neuron", 1e-300),
     "pattern_0007: 70 neurons at frames_per_neuron 1e-300 span 1 capture frames; every pattern must span at "
     "least 4"),
    # capture fps 1e9: a 0.5 s shot drew chains of 10^8 joins (MemoryError)
    (lambda d: d.__setitem__("fps", 1e9), "fps: 1000000000.0 is greater than the maximum of 100000"),
])
def test_a_pattern_plays_within_its_limits(tmp_path, edit, message):
    doc = json.loads(PATTERNS.read_text())
    edit(doc)
    bad = tmp_path / "p.json"
    bad.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=re.escape(f"{bad}: {message}")):
        export.load_input(bad)
    if "pattern_0003" in message:  # as the CLI meets it
        r = run_cli("export", str(bad), "-o", str(tmp_path / "out"))
        assert r.returncode == 2 and f"{bad}: pattern_0003: 70 neurons" in r.stderr and "Traceback" not in r.stderr


def test_a_pattern_at_the_span_limit_plays(tmp_path):
    doc = json.loads(PATTERNS.read_text())
    doc["patterns"] = doc["patterns"][:4]
    doc["patterns"][0]["frames_per_neuron"] = 10_000 / 69  # 70 neurons: exactly MAX_PATTERN_FRAMES
    tracks = scene.build_tracks(check_patterns(doc, "p.json"), scenefile.load_scene(None, leaves=2, duration=0.5))
    assert tracks.position.shape == (2, 15, 3)
