"""Readers never leave their folder (issue 16): glTF buffer and image URIs, USD sublayers, references, payloads and
asset paths. ``render`` refuses them unless ``--allow-outside``; ``validate`` fails a folder that names them."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import pytest

from leafusd import render, validate
from leafusd.errors import InputError
from leafusd.exchange import gltf_read, usd_read
from leafusd.files import confine

from .conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"


@pytest.fixture(scope="module")
def export_dir(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("confine") / "export"
    r = run_cli("export", str(PATTERNS), "-o", str(out), "--leaves", "3", "--duration", "0.3", "--format",
                "usda,gltf", "--quiet")
    assert r.returncode == 0, r.stderr
    return out


@pytest.fixture
def folder(export_dir, tmp_path) -> Path:
    """A copy of the export, with a secret beside it (outside it) that no reader may open."""
    copy = tmp_path / "export"
    shutil.copytree(export_dir, copy)
    (tmp_path / "secret.bin").write_bytes((copy / "leaffall.bin").read_bytes())  # the right size, even
    shutil.copy(copy / "textures" / "maple_front.png", tmp_path / "secret.png")
    return copy


def with_uri(folder: Path, kind: str, uri: str) -> Path:
    doc = json.loads((folder / "leaffall.gltf").read_text())
    doc[kind][0]["uri"] = uri
    bad = folder / "bad.gltf"
    bad.write_text(json.dumps(doc))
    return bad


@pytest.mark.parametrize("uri", ["/etc/passwd", "../../../../etc/passwd", "../secret.bin", "file:///etc/passwd",
                                 "%2e%2e/secret.bin", "..%2fsecret.bin", "/dev/zero", "http://example.com/x.bin",
                                 "sub/../../secret.bin"])
def test_a_buffer_outside_the_folder_is_refused_and_its_size_not_told(folder, uri):
    bad = with_uri(folder, "buffers", uri)
    with pytest.raises(InputError, match=r"bad\.gltf: buffer 0 .* is refused: .*only reads files inside") as e:
        render.read_scene(bad)
    assert "bytes" not in str(e.value)  # the file's size outside is not leaked
    r = run_cli("render", str(bad), "-o", str(folder / "frames"))
    assert r.returncode == 2 and "is refused" in r.stderr and "Traceback" not in r.stderr
    assert not (folder / "frames").exists()


@pytest.mark.parametrize("uri", ["../secret.png", "/etc/shadow", "%2E%2E/secret.png", "file:../secret.png"])
def test_an_image_outside_the_folder_is_refused(folder, uri):
    with pytest.raises(InputError, match=r"image 0 .* is refused"):
        render.read_scene(with_uri(folder, "images", uri))


def test_a_symlink_out_of_the_folder_is_refused(folder):
    (folder / "link.bin").symlink_to(folder.parent / "secret.bin")
    (folder / "dev.bin").symlink_to("/dev/zero")
    for name in ("link.bin", "dev.bin"):
        with pytest.raises(InputError, match="resolves outside"):
            render.read_scene(with_uri(folder, "buffers", name))


def test_a_device_or_folder_inside_is_refused(folder):
    os.mkfifo(folder / "pipe.bin")  # opening it would block for ever
    (folder / "dir.bin").mkdir()
    for name, why in (("pipe.bin", "it is a FIFO, not a file"), ("dir.bin", "not a regular file")):
        with pytest.raises(InputError, match=why):
            render.read_scene(with_uri(folder, "buffers", name))


def test_allow_outside_reads_a_file_beside_the_folder(folder):
    bad = with_uri(folder, "buffers", "../secret.bin")
    scene = render.read_scene(bad, allow_outside=True)
    assert len(scene.cards) == len(render.read_scene(folder / "leaffall.gltf").cards)
    r = run_cli("render", str(bad), "-o", str(folder / "f"), "--frames", "0", "--size", "64x36", "--allow-outside")
    assert r.returncode == 0, r.stderr


def test_a_buffer_larger_than_it_says_is_refused(folder):
    (folder / "big.bin").write_bytes((folder / "leaffall.bin").read_bytes() + b"\0" * 64)
    with pytest.raises(InputError, match=r"buffer 0 'big\.bin' holds \d+ bytes, more than the \d+ it declares"):
        render.read_scene(with_uri(folder, "buffers", "big.bin"))


def test_the_rule_itself():
    here = ROOT / "samples"
    assert confine.outside(here, "scenes/autumn_street.toml") is None
    assert confine.outside(here, "scenes/../scenes/autumn_street.toml") is None
    assert "absolute" in confine.outside(here, str(here / "scenes" / "autumn_street.toml"))
    assert "outside" in confine.outside(here, "../README.md")
    assert "URI" in confine.outside(here, "https://example.com/a.png")
    assert "empty" in confine.outside(here, "")


# ---------------------------------------------------------------------------------------------- USD
def stage_text(body: str, header: str = "") -> str:
    return f'#usda 1.0\n(\n    defaultPrim = "World"\n    metersPerUnit = 1\n    upAxis = "Y"\n{header})\n{body}\n'


def test_a_stage_that_only_references_an_outside_file_is_refused(folder):
    outer = folder.parent / "elsewhere"
    shutil.copytree(folder, outer)  # a full stage outside, with its own cards
    (folder / "ref.usda").write_text(stage_text(f'def Xform "World" (references = @{outer}/leaffall.usda@) {{}}'))
    (folder / "rel.usda").write_text(stage_text('def Xform "World" (references = @../elsewhere/leaffall.usda@) {}'))
    sub = '    subLayers = [@../elsewhere/leaffall.usda@]\n'
    (folder / "sub.usda").write_text(stage_text('def Xform "World" {}', sub))
    (folder / "pay.usda").write_text(stage_text('def Xform "World" (payload = @../elsewhere/leaffall.usda@) {}'))
    for name in ("ref.usda", "rel.usda", "sub.usda", "pay.usda"):
        with pytest.raises(InputError, match=r"names files outside its folder.*elsewhere/leaffall\.usda"):
            render.read_scene(folder / name)
        r = run_cli("render", str(folder / name), "-o", str(folder / "f"))
        assert r.returncode == 2 and "--allow-outside" in r.stderr and not (folder / "f").exists()
    assert len(render.read_scene(folder / "rel.usda", allow_outside=True).cards) >= 6  # 3 leaves x 2 sides + plate


def test_a_layer_inside_that_names_a_file_outside_is_found(folder):
    (folder / "inner.usda").write_text(stage_text('def Xform "World" {\n asset a = @/etc/passwd@\n}'))
    (folder / "top.usda").write_text(stage_text('def Xform "World" {}', '    subLayers = [@inner.usda@]\n'))
    found = usd_read.outside_references(folder / "top.usda")
    assert len(found) == 1 and "inner.usda: /etc/passwd (it is an absolute path)" in found[0]


@pytest.mark.slow
def test_validate_names_every_outside_reference(folder, tmp_path):
    with_uri(folder, "buffers", "../secret.bin").rename(folder / "outside.gltf")
    stage = (folder / "leaffall.usda").read_text().replace("@textures/maple_front.png@",
                                                          f"@{folder / 'textures' / 'maple_front.png'}@")
    (folder / "leaffall.usda").write_text(stage)
    findings = {(f.check, f.asset): f for f in validate.validate(folder)}
    bad = findings[("self-contained", "outside.gltf")]
    assert bad.status == "fail" and bad.messages == ["buffer 0 ../secret.bin (it resolves outside "
                                                     f"{folder.resolve()})"]
    usda = findings[("self-contained", "leaffall.usda")]
    assert usda.status == "fail" and any("maple_front.png (it is an absolute path)" in m for m in usda.messages)
    assert findings[("self-contained", "leaffall.gltf")].status == "pass"
    r = run_cli("validate", str(folder))
    assert r.returncode == 1 and "FAIL  self-contained  outside.gltf" in r.stdout


@pytest.mark.slow
def test_an_export_is_self_contained(export_dir):
    for asset in ("leaffall.usda", "leaffall.gltf"):
        assert [f for f in validate.validate(export_dir) if f.check == "self-contained" and f.asset == asset][0] \
            .status == "pass"
    assert gltf_read.outside_references(export_dir / "leaffall.gltf") == []


# ---------------------------------------------------------------------------------------------- leftovers as input
def test_input_listings_skip_hidden_and_temporary_files(tmp_path):
    from leafusd.files import video

    good = tmp_path / "clips"
    good.mkdir()
    for name in ("clip_000.mp4", ".clip_001.a1b2.mp4", ".x.k3j2.mp4", ".hidden.avi"):
        (good / name).write_bytes(b"")
    (good / ".frames").mkdir()
    (good / ".frames" / "frame_0001.png").write_bytes(b"")
    assert video.list_inputs([good]) == [good / "clip_000.mp4"]


@pytest.mark.slow
def test_synth_refuses_a_folder_with_footage_unless_forced(tmp_path):
    out = tmp_path / "f"
    assert run_cli("synth", "-o", str(out), "--clips", "2", "--size", "160x140", "--quiet").returncode == 0
    r = run_cli("synth", "-o", str(out), "--clips", "1", "--size", "160x140")
    assert r.returncode == 2 and "already holds footage (capture.json, clip_000.mp4" in r.stderr
    assert "--force" in r.stderr and len(list(out.glob("clip_*"))) == 2
    assert run_cli("synth", "-o", str(out), "--clips", "1", "--size", "160x140", "--force", "--quiet").returncode == 0
    truth = json.loads((out / "truth.json").read_text())
    assert [p.name for p in sorted(out.glob("clip_*"))] == ["clip_000.mp4"] and len(truth["sequences"]) == 1


@pytest.mark.parametrize("entry", ["../secret.png", "/etc/passwd", "%2e%2e/secret.png"])
@pytest.mark.slow
def test_a_reference_manifest_is_confined_to_its_folder(export_dir, tmp_path, entry):
    ref = tmp_path / "ref"
    r = run_cli("render", str(export_dir / "leaffall.usda"), "--reference-out", str(ref), "--size", "64x36")
    assert r.returncode == 0, r.stderr
    shutil.copy(export_dir / "textures" / "maple_front.png", tmp_path / "secret.png")
    manifest = json.loads((ref / "manifest.json").read_text())
    manifest["files"][0] = entry
    (ref / "manifest.json").write_text(json.dumps(manifest))
    found = [f for f in validate.validate(export_dir, reference=ref) if f.check == "reference"]
    assert found and all(f.status == "fail" for f in found)
    assert any("names files outside its folder" in f.detail and entry in f.messages[0] for f in found)


# ---------------------------------------------------------------------------------------------- found by test_fuzz.py
@pytest.mark.parametrize(("uri", "why"), [
    ("a" * 300, "the OS refuses the name (File name too long)"),  # Path.exists() raised OSError (the example)
    ("x/" * 3000, "the OS refuses the name (File name too long)"),
    ("x\x00y.bin", "the OS refuses the name (embedded null byte)"),
])
def test_a_uri_that_no_file_can_have_is_refused(folder, uri, why):
    for kind in ("buffers", "images"):
        for allow_outside in (False, True):  # allowed outside, a name must still be one
            with pytest.raises(InputError, match=re.escape(f"{uri!r} is refused: {why}")):
                render.read_scene(with_uri(folder, kind, uri), allow_outside=allow_outside)
        assert any(why in m for m in gltf_read.outside_references(folder / "bad.gltf"))  # what validate reports


@pytest.mark.parametrize("kind", ["buffers", "images"])
def test_a_missing_file_inside_is_blamed_on_the_gltf_that_names_it(folder, kind):
    """The message named the missing buffer's path and not the glTF (found by the fuzzing)."""
    bad = with_uri(folder, kind, "missing.bin")
    what = "buffer 0" if kind == "buffers" else "image 0"
    with pytest.raises(InputError, match=re.escape(f"{bad}: {what} 'missing.bin': cannot read "
                                                   f"{folder.resolve() / 'missing.bin'} (No such file")):
        render.read_scene(bad)


@pytest.mark.parametrize(("sprite", "message"), [
    ("a" * 300, "is not a usable file name (File name too long)"),  # is_file() raised OSError (the example)
    ("x/" * 3000, "... (6000 characters) is not a usable file name (File name too long)"),
    ("x\\u0000y.png", "is not a usable file name (embedded null byte)"),
    ("/dev/zero", "'/dev/zero' is a character device, not a file"),
    ("pipe.png", "'pipe.png' is a FIFO, not a file"),
    (".", "'.' is a folder, not a file"),
])
def test_a_scene_naming_a_sprite_no_file_can_be_is_refused(tmp_path, sprite, message):
    from leafusd.exchange import scenefile

    os.mkfifo(tmp_path / "pipe.png")  # opening it would block for ever
    scene = tmp_path / "s.toml"
    scene.write_text(f'[[species]]\nname = "x"\nsprite = "{sprite}"\n')
    with pytest.raises(InputError, match=re.escape(f"{scene}: species[0].sprite: ") + ".*" + re.escape(message)):
        scenefile.load_scene(scene)
