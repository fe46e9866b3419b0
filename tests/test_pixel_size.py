"""The pixel size, asked for early: ``extract`` warns when it writes none, and ``export``'s refusal says how to give
one (``extract --pixel-size``, or the scene key ``pixel_size``) and how to measure it."""

from __future__ import annotations

import json

import pytest

from leafusd.resources import resource_dir
from leafusd.scene.build import PIXEL_SIZE_HOWTO

from .conftest import run_cli
from .test_extract import falling, make_frames, write

SAMPLES = resource_dir("samples")


def test_the_advice_names_the_option_the_scene_key_and_the_ruler():
    assert "leafusd extract --pixel-size M" in PIXEL_SIZE_HOWTO
    assert "the scene key pixel_size = M" in PIXEL_SIZE_HOWTO
    assert "metres per capture pixel" in PIXEL_SIZE_HOWTO and "ruler" in PIXEL_SIZE_HOWTO


@pytest.fixture(scope="module")
def clip(tmp_path_factory):
    """A clip with no capture.json beside it: nothing says how large its pixels are."""
    return write(tmp_path_factory.mktemp("clip") / "fall.avi", make_frames(40, falling))


def test_extract_warns_when_it_writes_no_pixel_size(clip, tmp_path):
    out = tmp_path / "features.json"
    r = run_cli("extract", str(clip), "-o", str(out), "--quiet")
    assert r.returncode == 0, r.stderr
    warning = (f"{out} has no pixel size, which leafusd export needs to size the scene in metres; "
               f"{PIXEL_SIZE_HOWTO}")
    assert r.stderr == f"leafusd extract: warning: {warning}\n"
    assert "pixel_size" not in json.loads(out.read_text())
    doc = json.loads(run_cli("extract", str(clip), "-o", str(out), "--json").stdout)
    assert doc["warnings"] == [warning]


def test_extract_says_nothing_when_given_a_pixel_size(clip, tmp_path):
    out = tmp_path / "features.json"
    r = run_cli("extract", str(clip), "-o", str(out), "--pixel-size", "0.0005", "--json")
    assert r.returncode == 0, r.stderr
    assert "warning" not in r.stderr and json.loads(r.stdout)["warnings"] == []
    assert json.loads(out.read_text())["pixel_size"] == 0.0005


def test_exports_refusal_names_extract_pixel_size_and_the_scene_key(tmp_path):
    patterns = json.loads((SAMPLES / "patterns" / "maple.json").read_text())
    del patterns["pixel_size"]
    bare = tmp_path / "bare.json"
    bare.write_text(json.dumps(patterns))
    r = run_cli("export", str(bare), "-o", str(tmp_path / "out"), "--scene",
                str(SAMPLES / "scenes" / "autumn_street.toml"), "--leaves", "10", "--duration", "0.5")
    assert r.returncode == 2
    assert r.stderr == ("leafusd export: error: pixel_size: the patterns do not say how large a capture pixel is, so "
                        f"the scene cannot be sized in metres; {PIXEL_SIZE_HOWTO}\n")
    assert not (tmp_path / "out").exists() or not [p for p in (tmp_path / "out").iterdir()]
