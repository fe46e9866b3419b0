"""``leafusd samples``: the shipped samples listed, and copied where a wheel user can run the quick start."""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

from leafusd import shipped
from leafusd.exchange.scenefile import load_scene
from leafusd.files import publish
from leafusd.resources import resource_dir

from .conftest import run_cli

SAMPLES = resource_dir("samples")


def test_the_listing_names_every_shipped_sample():
    r = run_cli("samples")
    assert r.returncode == 0, r.stderr
    for group in shipped.GROUPS:
        names = sorted(p.name for p in (SAMPLES / group).iterdir() if p.is_file())
        assert names and f"{group}/: {', '.join(names)}" in r.stdout.splitlines()
    doc = json.loads(run_cli("samples", "--json").stdout)
    assert doc["command"] == "samples" and doc["warnings"] == [] and doc["outputs"] == []
    assert doc["summary"]["scenes"] == ["autumn_street.toml", "cherry_blossom.toml"]
    assert "maple_03_back.png" in doc["summary"]["sprites"]


def test_a_copy_holds_the_samples_and_its_scenes_find_their_files(tmp_path):
    out = tmp_path / "s" / "samples"
    r = run_cli("samples", "copy", str(tmp_path / "s"), "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    listed = shipped.sample_files()
    expected = sorted([out / "README.md"] + [out / g / n for g, names in listed.items() for n in names])
    assert doc["outputs"] == [str(p) for p in expected] and doc["summary"]["files"] == len(expected)
    assert sorted(p for p in (tmp_path / "s").rglob("*") if p.is_file()) == expected  # nothing else, none hidden
    assert doc["summary"] == {"folder": str(out), "files": len(expected)}
    for p in expected:
        assert p.read_bytes() == (SAMPLES / p.relative_to(out)).read_bytes(), p
    cfg = load_scene(out / "scenes" / "autumn_street.toml")
    assert cfg.background == out / "backgrounds" / "autumn_forest.png"  # the scene's paths are relative to it
    assert [sp.sprite for sp in cfg.species] == [out / "sprites" / f"maple_0{i}.png" for i in (3, 5, 2)]
    assert [sp.sprite_back for sp in cfg.species] == [out / "sprites" / f"maple_0{i}_back.png" for i in (3, 5, 2)]


def test_the_quick_starts_paths_work_where_the_samples_were_copied(tmp_path):
    (tmp_path / "footage").mkdir()  # a folder of the user's, not empty
    r = subprocess.run([sys.executable, "-m", "leafusd.cli", "samples", "copy", "."], capture_output=True, text=True,
                       cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert r.stdout == ("copied 24 sample files into samples (scenes/, patterns/, features/, sprites/, backgrounds/); "
                        "try: leafusd export samples/patterns/maple.json -o out --scene "
                        "samples/scenes/autumn_street.toml\n")
    r = subprocess.run([sys.executable, "-m", "leafusd.cli", "export", "samples/patterns/maple.json", "-o", "out",
                        "--scene", "samples/scenes/autumn_street.toml", "--leaves", "12", "--duration", "0.5",
                        "--format", "glb", "--quiet"], capture_output=True, text=True, cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "out" / "autumn_street.glb").stat().st_size > 1000


def test_a_samples_folder_that_holds_anything_is_refused_without_force(tmp_path):
    (tmp_path / "samples").mkdir()
    (tmp_path / "samples" / "mine.txt").write_text("mine")
    r = run_cli("samples", "copy", str(tmp_path))
    assert r.returncode == 2
    assert r.stderr == (f"leafusd samples: error: {tmp_path / 'samples'}: already holds files (mine.txt); copy the "
                        "samples into another folder, or pass --force to replace the sample files in it\n")
    assert [p.relative_to(tmp_path).as_posix() for p in tmp_path.rglob("*")] == ["samples", "samples/mine.txt"]


def test_force_replaces_the_sample_files_and_keeps_the_rest(tmp_path):
    outside = tmp_path / "outside"
    outside.mkdir()
    out = tmp_path / "s" / "samples"
    (out / "scenes").mkdir(parents=True)
    (out / "scenes" / "mine.toml").write_text("mine")
    (out / "scenes" / "autumn_street.toml").write_text("an old copy")
    (out / "sprites").symlink_to(outside, target_is_directory=True)  # replaced, never written through
    killed = Path(tempfile.mkdtemp(prefix=publish.swap_prefix(out), dir=out.parent))  # what a killed copy left
    (out.parent / ".leafusd-samples-abc123").mkdir()  # a folder of the user's: not mkdtemp's name, so kept
    written = shipped.copy_samples(out.parent, force=True)
    assert len(written) == 24 and out / "scenes" / "mine.toml" not in written
    assert (out / "scenes" / "mine.toml").read_text() == "mine"
    assert (out / "scenes" / "autumn_street.toml").read_bytes() == \
        (SAMPLES / "scenes" / "autumn_street.toml").read_bytes()
    assert not (out / "sprites").is_symlink() and (out / "sprites" / "maple_00.png").is_file()
    assert list(outside.iterdir()) == []
    assert not killed.exists() and [p.name for p in out.parent.glob(".*")] == [".leafusd-samples-abc123"]


@pytest.mark.parametrize(("argv", "message"), [
    (["samples", "copy"], "copy needs the folder to copy the samples into: leafusd samples copy DIR"),
    (["samples", "list", "x"], "a folder (x) goes with 'copy': leafusd samples copy x"),
])
def test_a_folder_goes_with_copy_only(argv, message):
    r = run_cli(*argv)
    assert r.returncode == 2 and r.stderr.strip().endswith(f"leafusd samples: error: {message}"), r.stderr


@pytest.mark.parametrize("file", ["f", "f/samples"])
def test_a_file_is_not_a_folder_to_copy_into(tmp_path, file):
    (tmp_path / file).parent.mkdir(exist_ok=True)
    (tmp_path / file).write_text("x")
    r = run_cli("samples", "copy", str(tmp_path / "f"))
    assert r.returncode == 2
    assert r.stderr == f"leafusd samples: error: {tmp_path / file}: is a file; give a folder to copy the samples into\n"
