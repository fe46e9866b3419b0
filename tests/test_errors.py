"""Every failure a clear error (issue 16): exit 2, the file and the key named, no traceback and no "internal
error" (exit 3 is for bugs). The issue's examples, and more of each kind."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from leafusd.errors import InputError

from .conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"


def refused(r, *fragments: str) -> None:
    assert r.returncode == 2, (r.returncode, r.stderr)
    assert "Traceback" not in r.stderr and "internal error" not in r.stderr, r.stderr
    for f in fragments:
        assert f in r.stderr, (f, r.stderr)


@pytest.mark.parametrize("text", ["[" * 200_000 + "]" * 200_000, '{"a":' * 100_000 + "1" + "}" * 100_000])
@pytest.mark.parametrize("command", ["learn", "compare", "export", "plot"])
def test_deeply_nested_json_is_refused(tmp_path, command, text):
    deep = tmp_path / "deep.json"
    deep.write_text(text)
    args = {"learn": ["learn", str(deep), "-o", str(tmp_path / "p.json")],
            "compare": ["compare", str(deep), str(deep)],
            "export": ["export", str(deep), "-o", str(tmp_path / "out")],
            "plot": ["plot", str(deep), "-o", str(tmp_path / "p.png")]}[command]
    refused(run_cli(*args), "deep.json", "nests arrays or objects too deeply")


@pytest.mark.parametrize("text", ["[1, 2]", '"features"', "3.5"])
def test_valid_json_that_is_not_an_object_is_called_so(tmp_path, text):
    f = tmp_path / "f.json"
    f.write_text(text)
    refused(run_cli("learn", str(f), "-o", str(tmp_path / "p.json")), "f.json: valid JSON, but a", "not an object")


@pytest.mark.parametrize(("toml", "key"), [
    ("[wind]\nvelocity = [nan, 0.0]\n", "wind.velocity[0]: nan is not a finite number"),
    ("pixel_size = inf\n", "pixel_size: inf"),
    ("slow_motion = 1e-300\n", "slow_motion: 1e-300 is less than the minimum of 0.01"),
    ("[layers]\nnear = 1e-300\n", "layers.near: 1e-300 is less than the minimum"),
    ("[layers]\nfar = 1e300\n", "layers.far: 1e+300 is greater than the maximum"),
    ("[camera]\nfov = nan\n", "camera.fov: nan is not a finite number"),
    ("[wind]\ngust_duration = -inf\n", "wind.gust_duration: -inf"),
])
def test_scene_numbers_that_are_not_finite_or_in_range_are_refused(tmp_path, toml, key):
    (tmp_path / "s.toml").write_text(toml)
    refused(run_cli("export", str(PATTERNS), "-o", str(tmp_path / "out"), "--scene", str(tmp_path / "s.toml")),
            "s.toml: ", key)
    assert not (tmp_path / "out").exists() or not any((tmp_path / "out").iterdir())


@pytest.mark.parametrize(("option", "value"), [("--fps", "nan"), ("--duration", "nan"), ("--duration", "inf"),
                                               ("--fps", "-inf")])
def test_export_options_that_are_not_finite_are_refused(tmp_path, option, value):
    r = run_cli("export", str(PATTERNS), "-o", str(tmp_path / "out"), option, value)
    refused(r, f"{option.lstrip('-')}: ")


@pytest.mark.parametrize(("key", "length"), [("l1", 10), ("dy", 80), ("theta", 30)])
def test_patterns_with_columns_of_unequal_length_are_refused(tmp_path, key, length):
    doc = json.loads(PATTERNS.read_text())
    doc["patterns"][3][key] = (doc["patterns"][3][key] * 2)[:length]
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(doc))
    refused(run_cli("export", str(bad), "-o", str(tmp_path / "out")), "bad.json", doc["patterns"][3]["id"],
            "features differ in length", f"{key} {length}")


@pytest.mark.parametrize(("out", "extra", "message"), [
    ("p.txt", [], "a plot is written as .png, .pdf, .svg"),
    ("p", [], "a plot is written as .png, .pdf, .svg"),
    ("p.jpeg", [], "a plot is written as"),
    ("q.png", ["--limit", "-3"], "--limit must be at least 1; got -3"),
    ("q.png", ["--limit", "0"], "--limit must be at least 1; got 0"),
])
def test_plot_outputs_and_limits_are_checked_first(tmp_path, out, extra, message):
    refused(run_cli("plot", str(PATTERNS), "-o", str(tmp_path / out), *extra), message)
    assert not list(tmp_path.iterdir())


@pytest.mark.parametrize("name", ["", "a\nb", "tab\there", "bell\x07"])
def test_export_names_with_control_characters_or_empty_are_refused(tmp_path, name):
    refused(run_cli("export", str(PATTERNS), "-o", str(tmp_path / "out"), "--name", name), "--name")


def features_doc() -> dict:
    return json.loads((ROOT / "samples" / "features" / "maple_small.json").read_text())


@pytest.mark.parametrize("change", ["duplicate", "gap", "backwards"])
def test_features_with_duplicate_ids_or_broken_frames_are_refused(tmp_path, change):
    doc = features_doc()
    s = doc["sequences"]
    if change == "duplicate":
        s[1]["id"] = s[0]["id"]
        message = "sequence ids must be unique"
    else:
        s[0]["frames"] = [f + (5 if change == "gap" and k > 3 else 0) for k, f in enumerate(s[0]["frames"])]
        if change == "backwards":
            s[0]["frames"] = s[0]["frames"][::-1]
        message = "its frames are not consecutive"
    bad = tmp_path / "f.json"
    bad.write_text(json.dumps(doc))
    refused(run_cli("learn", str(bad), "-o", str(tmp_path / "p.json")), "f.json", message)


def test_compare_with_no_shared_frame_is_an_error(tmp_path):
    doc = features_doc()
    other = json.loads(json.dumps(doc))
    for s in other["sequences"]:
        s["source"] = "elsewhere.mp4"
    for name, d in (("a.json", doc), ("b.json", other)):
        (tmp_path / name).write_text(json.dumps(d))
    refused(run_cli("compare", str(tmp_path / "a.json"), str(tmp_path / "b.json")), "share no frame")


@pytest.mark.parametrize("name", ["x" * 250 + ".json", "y" * 200 + ".json"])
def test_a_long_legal_output_name_can_be_written(tmp_path, name):
    r = run_cli("learn", str(ROOT / "samples" / "features" / "maple_small.json"), "-o", str(tmp_path / name),
                "--networks", "2", "--steps", "200", "--quiet")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / name).is_file() and [p.name for p in tmp_path.iterdir()] == [name]


@pytest.mark.parametrize("target", ["folder", "under_a_file"])
def test_write_errors_name_the_users_path_not_a_temporary_one(tmp_path, target):
    out = tmp_path / "p.json"
    if target == "folder":
        out.mkdir()
    else:  # its folder is a file (the CI runs as root, which no permission stops)
        (tmp_path / "file.txt").write_text("")
        out = tmp_path / "file.txt" / "p.json"
    r = run_cli("learn", str(ROOT / "samples" / "features" / "maple_small.json"), "-o", str(out),
                "--networks", "2", "--steps", "200")
    refused(r, str(out))
    assert ".p." not in r.stderr  # the temporary name is not what the user sees


@pytest.mark.slow
def test_a_missing_input_does_not_lose_the_batch(footage, tmp_path):
    clip = sorted(footage.glob("clip_*"))[0]
    out = tmp_path / "f.json"
    r = run_cli("extract", str(tmp_path / "typo.mp4"), str(clip), str(tmp_path / "gone"), "-o", str(out))
    assert r.returncode == 2, r.stderr  # some inputs were rejected, as for unreadable ones
    assert "typo.mp4: no such file or folder" in r.stderr and "gone: no such file or folder" in r.stderr
    doc = json.loads(out.read_text())
    assert len(doc["clips"]) == 1 and [x["reason"] for x in doc["rejected"]] == ["no such file or folder"] * 2


@pytest.mark.parametrize(("change", "message"), [
    (lambda p: {**p, "dy": [-abs(v) - 0.1 for v in p["dy"]]}, "these patterns do not fall"),
    (lambda p: {**p, "dy": [0.0 for _ in p["dy"]]}, "these patterns do not fall"),
    (lambda p: {**p, **{k: p[k][:2] for k in ("theta", "l1", "l2", "dx", "dy")}, "neurons": 2},
     "pattern_0000: 2 neurons at frames_per_neuron"),
])
@pytest.mark.parametrize("command", ["export", "plot"])
def test_patterns_that_cannot_make_a_fall_name_their_file(tmp_path, change, message, command):
    doc = json.loads(PATTERNS.read_text())
    doc["patterns"] = [change(p) for p in doc["patterns"]]
    bad = tmp_path / "odd patterns.json"
    bad.write_text(json.dumps(doc))
    scene = tmp_path / "s.toml"
    scene.write_text(f"patterns = {json.dumps(str(bad))}\n")
    args = (["export", str(bad), "-o", str(tmp_path / "out")] if command == "export"
            else ["plot", str(scene), "-o", str(tmp_path / "p.png")])
    refused(run_cli(*args), f"{bad}: {message}")
    assert not (tmp_path / "p.png").exists() and not (tmp_path / "out").exists()


@pytest.mark.parametrize(("option", "value"), [("--fps", "-5"), ("--fps", "0"), ("--fps", "nan"), ("--fps", "inf"),
                                               ("--pixel-size", "-1"), ("--pixel-size", "nan")])
@pytest.mark.slow
def test_extract_options_are_refused_before_any_work(footage, tmp_path, option, value):
    clip = sorted(footage.glob("clip_*"))[0]
    out, overlay = tmp_path / "f.json", tmp_path / "overlay"
    r = run_cli("extract", str(clip), "-o", str(out), "--overlay", str(overlay), f"{option}={value}")
    span = "above 0 and at most 100,000 fps" if option == "--fps" else "from 1e-06 to 1 m"
    refused(r, f"{option} must be {span}; got {float(value):g}")
    assert str(out) not in r.stderr  # the output is not blamed for an option
    assert not out.exists() and not overlay.exists()  # refused before the overlay folder, the first work


@pytest.mark.parametrize("value", ["nan", "inf", "-3"])
def test_validate_min_psnr_must_be_a_finite_level(tmp_path, value):
    refused(run_cli("validate", str(tmp_path), f"--min-psnr={value}"),
            f"--min-psnr must be a finite number of dB, at least 0; got {float(value)}")


FEATURES = ROOT / "samples" / "features" / "maple_small.json"


@pytest.mark.parametrize(("key", "value", "message"), [
    ("l1", 0.0, "l1 holds 0 at frame"),
    ("l2", -4.0, "l2 holds -4 at frame"),
    ("dx", 1e308, "dx holds 1e+308 at frame"),
    ("dy", -1e250, "dy holds -1e+250 at frame"),
])
@pytest.mark.parametrize("command", ["learn", "export"])
def test_features_that_cannot_be_learned_blame_the_features_not_the_output(tmp_path, key, value, message, command):
    doc = json.loads(FEATURES.read_text())
    seq = doc["sequences"][1]
    seq[key][5] = value
    bad = tmp_path / "bad features.json"
    bad.write_text(json.dumps(doc))
    out = tmp_path / ("p.json" if command == "learn" else "out")
    r = run_cli(command, str(bad), "-o", str(out), *(["--networks", "3", "--steps", "300"] if command == "learn"
                                                       else []))
    refused(r, f"{bad}: sequence {seq['id']!r}: {message} {seq['frames'][5]}")
    assert str(out) not in r.stderr and not out.exists()
    assert "RuntimeWarning" not in r.stderr


def missing_layers(folder: Path) -> Path:
    stage = folder / "m.usda"
    stage.write_text('#usda 1.0\n(\n    subLayers = [@missing.usda@]\n)\ndef Xform "a" (references = @nope.usda@) {}\n')
    return stage


def test_usd_diagnostics_are_kept_for_debug(tmp_path):
    stage = missing_layers(tmp_path)
    r = run_cli("render", str(stage), "-o", str(tmp_path / "frames"), "--frames", "0")
    refused(r, f"{stage}: USD cannot compose the stage: ", "@nope.usda@", "@missing.usda@")
    assert "Warning:" not in r.stderr and "stage.cpp" not in r.stderr
    v = run_cli("validate", str(tmp_path))
    assert v.returncode == 1 and "Warning:" not in v.stderr and "cpp" not in v.stderr + v.stdout, v.stderr
    assert "Found unresolvable external dependency 'missing.usda'" in v.stdout
    debug = run_cli("render", str(stage), "-o", str(tmp_path / "frames"), "--frames", "0", "--debug")
    assert "leafusd.usd: Could not load sublayer @missing.usda@" in debug.stderr


@pytest.mark.parametrize("damage", [lambda b: b[:300], lambda b: b[: len(b) // 2],
                                    lambda b: b"PXR-USDC" + b"\xff" * 64])
def test_a_corrupt_crate_is_named_with_usds_reason_only(tmp_path, damage):
    out = tmp_path / "x"
    assert run_cli("export", str(PATTERNS), "-o", str(out), "--leaves", "3", "--duration", "0.5",
                   "--format", "usdc").returncode == 0
    bad = out / "leaffall.usdc"
    bad.write_bytes(damage(bad.read_bytes()))
    r = run_cli("render", str(bad), "-o", str(tmp_path / "frames"))
    refused(r, f"{bad}: USD cannot open the file (")
    assert "pxrInternal" not in r.stderr and "Error in" not in r.stderr and ".cpp" not in r.stderr, r.stderr


@pytest.mark.slow
def test_opencv_complaints_are_kept_for_debug(tmp_path):
    import cv2
    import numpy as np

    frames = tmp_path / "frames"
    frames.mkdir()
    for k in range(12):
        cv2.imwrite(str(frames / f"f_{k:04d}.png"), np.full((64, 64, 3), 200, np.uint8))
    (frames / "f_0005.png").write_bytes(b"\x89PNG\r\n\x1a\n garbage")
    # a process: OpenCV reads its log level when it is loaded, and prints on file descriptor 2
    r = run_cli("extract", str(frames), "-o", str(tmp_path / "f.json"), "--fps", "25", process=True)
    refused(r, f"{frames}: f_0005.png: not a readable image")
    assert "grfmt_png" not in r.stderr and "[ERROR" not in r.stderr and "[ WARN" not in r.stderr, r.stderr
    assert "grfmt_png" in run_cli("extract", str(frames), "-o", str(tmp_path / "f.json"), "--fps", "25",
                                  "--debug", process=True).stderr


@pytest.mark.parametrize(("options", "message"), [
    (["--networks", "0"], "--networks must be at least 1, got 0"),
    (["--networks", "-3"], "--networks must be at least 1, got -3"),
    (["--jobs", "0"], "--jobs must be at least 1, got 0"),
    (["--clips", "0"], "--clips must be at least 1, got 0"),
])
def test_demo_options_are_refused_before_the_synthesis(tmp_path, options, message):
    out = tmp_path / "demo"
    refused(run_cli("demo", "-o", str(out), *options), message)
    assert not out.exists()
# ------------------------------------------------------------------------------- found by tests/test_fuzz.py
def with_token(doc: dict, place, token: str) -> str:
    """``doc`` as JSON text with ``token`` (a number no Python value writes) at ``place(doc)``'s spot."""
    place(doc, "zzTOKENzz")
    return json.dumps(doc).replace('"zzTOKENzz"', token)


@pytest.mark.parametrize(("token", "message"), [
    # numpy made an array of objects of this l2 column, and np.isfinite raised a TypeError (the fuzzing's example)
    ("-9223372036854777856", "the integer -9223372036854777856 is outside the 64-bit range leafusd reads"),
    ("18446744073709551616", "the integer 18446744073709551616 is outside the 64-bit range"),
    ("1" + "0" * 5000, "the integer 100000000000...000000 (5001 characters) is outside the 64-bit range"),
    ("1e400", "the number 1e400 is too large for a 64-bit float"),  # json reads it as inf, past the NaN check
    ("-2.5e308", "the number -2.5e308 is too large for a 64-bit float"),
])
def test_a_number_that_no_64_bit_type_holds_is_refused(tmp_path, token, message):
    from leafusd.files import jsonio

    bad = tmp_path / "f.json"
    bad.write_text(with_token(features_doc(), lambda d, v: d["sequences"][1]["l2"].__setitem__(1, v), token))
    with pytest.raises(InputError, match=re.escape(f"{bad}: {message}")):
        jsonio.read(bad, "leafusd.features")
    if token.startswith("-9"):  # as the fuzzing met it: learn and compare
        refused(run_cli("learn", str(bad), "-o", str(tmp_path / "p.json")), f"{bad}: {message}")
        refused(run_cli("compare", str(bad), str(bad)), f"{bad}: {message}")


def test_the_64_bit_ends_still_read():
    from leafusd.files import jsonio

    doc = jsonio.parse('{"a": 9223372036854775807, "b": -9223372036854775808, "c": 1.7976931348623157e308, '
                       '"d": 5e-324, "e": 1e-400}', source="x")
    assert doc == {"a": 2**63 - 1, "b": -(2**63), "c": 1.7976931348623157e308, "d": 5e-324, "e": 0.0}


@pytest.mark.parametrize(("toml", "message"), [
    ("[wind]\nvelocity = " + "[" * 100_000 + "]" * 100_000 + "\n", "its TOML nests arrays or tables too deeply"),
    ("name = " + "{a=" * 5000 + "1" + "}" * 5000 + "\n", "its TOML nests arrays or tables too deeply"),
    ("[[species]]\nname = [" + "[" * 2000 + "]" * 2000 + "]\n", "its TOML nests arrays or tables too deeply"),
    ("seed = 1" + "0" * 5000 + "\n", "not a valid TOML file (Exceeds the limit (4300 digits) for integer string"),
])
def test_a_scene_that_tomllib_cannot_follow_is_refused(tmp_path, toml, message):
    """tomllib raised RecursionError and ValueError, not TOMLDecodeError, for these (found by the fuzzing)."""
    from leafusd.exchange import scenefile

    scene = tmp_path / "s.toml"
    scene.write_text(toml)
    with pytest.raises(InputError, match=re.escape(f"{scene}: {message}")):
        scenefile.load_scene(scene)
    if toml.startswith("[wind]"):  # as the CLI meets it
        refused(run_cli("export", str(PATTERNS), "-o", str(tmp_path / "out"), "--scene", str(scene)),
                f"{scene}: {message}")


def gltf_doc(small_export) -> dict:
    return json.loads((small_export / "autumn_street.gltf").read_text())


@pytest.mark.parametrize(("edit", "message"), [
    # sample() raised an InputError that named no file (the fuzzing's example: interpolation "[]")
    (lambda d: d["animations"][0]["samplers"][0].__setitem__("interpolation", "[]"),
     "animation sampler 0: interpolation must be LINEAR, STEP or CUBICSPLINE, not '[]'"),
    (lambda d: d["animations"][0]["samplers"][1].__setitem__("interpolation", "SMOOTH"),
     "animation sampler 1: interpolation must be LINEAR, STEP or CUBICSPLINE, not 'SMOOTH'"),
    # a .gltf's buffer without a uri was called "a GLB without its BIN chunk"
    (lambda d: d["buffers"][0].pop("uri"), "buffer 0 has no data (and no uri)"),
    # an image that does not decode named the image, not the glTF that names it
    (lambda d: d["images"][0].__setitem__("uri", "autumn_street.bin"),
     "image 0 (autumn_street.bin): not an image (OpenCV cannot decode it)"),
])
def test_gltf_errors_name_the_gltf_file(small_export, tmp_path, edit, message):
    from leafusd import render

    folder = tmp_path / "export"
    shutil.copytree(small_export, folder)
    doc = gltf_doc(small_export)
    edit(doc)
    (folder / "bad.gltf").write_text(json.dumps(doc))
    with pytest.raises(InputError, match=re.escape(f"{folder / 'bad.gltf'}") + r":? " + re.escape(message)):
        render.read_scene(folder / "bad.gltf")


@pytest.mark.parametrize(("edit", "message"), [
    # JSON Schema's "integer" takes -0.0; check_features' range() then raised TypeError (the fuzzing's example)
    (lambda d: d["sequences"][0]["frames"].__setitem__(0, -0.0), "sequences/0/frames/0: -0.0 is not of type 'integer'"),
    (lambda d: d["sequences"][2]["frame_size"].__setitem__(1, 420.0), "sequences/2/frame_size/1: 420.0 is not of type"),
])
def test_an_integer_written_as_a_float_is_refused_in_a_json_file(tmp_path, edit, message):
    doc = features_doc()
    edit(doc)
    bad = tmp_path / "f.json"
    bad.write_text(json.dumps(doc))
    refused(run_cli("learn", str(bad), "-o", str(tmp_path / "p.json")), f"{bad}: {message}")


@pytest.mark.parametrize(("toml", "message"), [
    ("[layers]\ncount = 2.0\n", "layers.count: 2.0 is not of type 'integer'"),  # np.linspace raised TypeError
    ("leaves = 3.0\n", "leaves: 3.0 is not of type 'integer'"),
    ("[wind]\ngusts = -0.0\n", "wind.gusts: -0.0 is not of type 'integer'"),
])
def test_an_integer_written_as_a_float_is_refused_in_a_scene(tmp_path, toml, message):
    from leafusd.exchange import scenefile

    scene = tmp_path / "s.toml"
    scene.write_text(toml)
    with pytest.raises(InputError, match=re.escape(f"{scene}: {message}")):
        scenefile.load_scene(scene)


def test_patterns_that_do_not_fall_are_refused_naming_the_file(tmp_path):
    """build_tracks said "these patterns do not fall" and named no file (the issue; the fuzzing met it too)."""
    doc = json.loads(PATTERNS.read_text())
    for p in doc["patterns"]:
        p["dy"] = [-abs(v) for v in p["dy"]]
    bad = tmp_path / "rising.json"
    bad.write_text(json.dumps(doc))
    refused(run_cli("export", str(bad), "-o", str(tmp_path / "out")),
            f"{bad}: these patterns do not fall (mean dy <= 0)")


@pytest.mark.parametrize(("key", "cut"), [("cx", 3), ("elongation", 3), ("dy", 1)])
def test_compare_refuses_columns_of_unequal_length(tmp_path, key, cut):
    """compare raised IndexError (exit 3) on these; learn let a short elongation through (found by the fuzzing)."""
    doc = features_doc()
    doc["sequences"][0][key] = doc["sequences"][0][key][:-cut]
    bad = tmp_path / "f.json"
    bad.write_text(json.dumps(doc))
    message = f"{bad}: sequence 'clip_000': {key} has {68 - cut} values for 68 frames"
    refused(run_cli("compare", str(bad), str(ROOT / "samples" / "features" / "maple_small.json")), message)
    refused(run_cli("compare", str(ROOT / "samples" / "features" / "maple_small.json"), str(bad)), message)
    refused(run_cli("learn", str(bad), "-o", str(tmp_path / "p.json")), message)


@pytest.mark.parametrize("value", [float("nan"), float("inf"), -float("inf")])
def test_a_gltf_accessor_that_holds_no_finite_number_is_refused(tmp_path, value):
    import struct

    out = tmp_path / "x"
    assert run_cli("export", str(PATTERNS), "-o", str(out), "--leaves", "3", "--duration", "0.5",
                   "--format", "gltf").returncode == 0
    gltf = out / "leaffall.gltf"
    doc = json.loads(gltf.read_text())
    index, acc = next((i, a) for i, a in enumerate(doc["accessors"]) if a["componentType"] == 5126)
    view = doc["bufferViews"][acc["bufferView"]]
    bin_path = out / doc["buffers"][view["buffer"]]["uri"]
    data = bytearray(bin_path.read_bytes())
    at = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    data[at:at + 4] = struct.pack("<f", value)
    bin_path.write_bytes(bytes(data))
    r = run_cli("render", str(gltf), "-o", str(tmp_path / "frames"))
    refused(r, f"{gltf}: accessor {index} holds values that are not finite numbers")
    assert "RuntimeWarning" not in r.stderr


def test_pygltflibs_asides_on_a_damaged_glb_are_kept_for_debug(tmp_path):
    """pygltflib warns on what it skips (an unknown chunk, an odd version); leafusd's message says what is
    wrong, and --debug shows pygltflib's lines too, under leafusd.gltf."""
    import struct

    text = json.dumps({"asset": {"version": "2.0"}, "scenes": [{"nodes": []}], "scene": 0}).encode()
    text += b" " * (-len(text) % 4)
    body = struct.pack("<I4s", len(text), b"JSON") + text + struct.pack("<I4s", 4, b"ODD!") + b"abcd"
    (tmp_path / "odd.glb").write_bytes(b"glTF" + struct.pack("<II", 2, 12 + len(body)) + body)
    r = run_cli("render", str(tmp_path / "odd.glb"), "-o", str(tmp_path / "x.gif"))
    assert r.returncode == 2
    assert r.stderr.strip().splitlines() == [f"leafusd render: error: {tmp_path / 'odd.glb'}: the glTF file has no "
                                             "mesh to draw"]
    r = run_cli("--debug", "render", str(tmp_path / "odd.glb"), "-o", str(tmp_path / "x.gif"))
    assert r.returncode == 2 and "leafusd.gltf: " in r.stderr and "unknown type 'ODD!'" in r.stderr
