"""The format registry: a toy format, registered from this test only, is written by ``export``, read by
``render``, checked by ``validate`` and offered by the CLI, with no edit to any of them."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import pytest

from leafusd import cli, exchange, export, render, validate
from leafusd.compositor import psnr
from leafusd.errors import InputError
from leafusd.exchange import scenefile
from leafusd.exchange.gltf_read import trs_matrices
from leafusd.exchange.layout import ExportLayout
from leafusd.files import image, jsonio
from leafusd.renderscene import Camera, Card, RenderScene
from leafusd.scene import card_geometry

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "samples" / "scenes" / "cherry_blossom.toml"  # tilt mode: cards turn over in 3-D
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"


def write_toy(path: Path, layout: ExportLayout) -> None:
    """The toy format: JSON of each card (its size, texture and side), its matrices and where it shows."""
    tracks = layout.tracks
    world = [trs_matrices(tracks.position[i], layout.rotation_xyzw[i], tracks.exported_scale()[i])
             for i in range(len(tracks.ids))]
    cards = []
    for i in range(len(tracks.ids)):  # both cards back to back: the leaf's turn shows one
        k = int(tracks.species[i])
        for s in range(2):
            cards.append({"size": [float(v) for v in tracks.card[k]], "texture": layout.textures[k][s],
                          "turned": bool(s), "world": world[i].tolist(), "visible": tracks.visible[i].tolist()})
    doc = {"name": layout.name, "fps": tracks.fps, "frames": tracks.frames, "cutoff": layout.cutoff,
           "camera": tracks.camera, "cards": cards}
    path.write_text(json.dumps(doc))


def read_toy(path: Path, *, allow_outside: bool = False) -> RenderScene:
    try:
        doc = json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise InputError(f"{path}: not a toy file ({e})") from None
    cards = []
    for n, c in enumerate(doc["cards"]):
        pts, st, _ = card_geometry(*c["size"], facing_back=c["turned"])
        cards.append(Card(name=f"card_{n}", points=pts.astype(np.float64), uv=np.c_[st[:, 0], 1 - st[:, 1]],
                          faces=np.array([[0, 1, 2], [0, 2, 3]]), texture=image.read_rgba(path.parent / c["texture"]),
                          cutoff=doc["cutoff"], world=np.array(c["world"]), visible=np.array(c["visible"])))
    cam = np.eye(4)
    cam[:3, 3] = doc["camera"]["position"]
    return RenderScene(name=doc["name"], fps=doc["fps"], frames=doc["frames"], cards=cards,
                       camera=Camera(world=cam, fov=doc["camera"]["fov"], aspect=doc["camera"]["aspect"]),
                       source=str(path))


@pytest.fixture
def toy():
    fmt = exchange.register(exchange.Format("toy", (".toy",), "a test's JSON of cards", writer=write_toy,
                                            reader=read_toy))
    yield fmt
    exchange.unregister("toy")
    assert "toy" not in exchange.writable()


def small_export(folder: Path, formats: list[str]) -> dict:
    cfg = scenefile.load_scene(SCENE, leaves=20, duration=0.6)
    cfg.background = None  # the toy draws no plate
    return export.export(jsonio.read(PATTERNS, "leafusd.patterns"), cfg, folder, formats=formats)


def test_a_toy_format_is_written_by_export_and_read_by_render(toy, tmp_path):
    summary = small_export(tmp_path, ["usdc", "toy"])
    assert [Path(f).name for f in summary["files"]] == ["cherry_blossom.usdc", "cherry_blossom.toy"]
    frames = list(range(0, summary["frames"], 3))
    got = render.render_frames(render.read_scene(tmp_path / "cherry_blossom.toy"), frames, (320, 180))
    want = render.render_frames(render.read_scene(tmp_path / "cherry_blossom.usdc"), frames, (320, 180))
    drawn = want.reshape(len(frames), -1).max(axis=1) > 0
    assert drawn.sum() >= len(frames) // 2  # leaves are drawn (they appear over time), not only black frames
    assert min(psnr(a, b) for a, b in zip(got, want, strict=True)) >= validate.AGREE_PSNR
    summary = render.render(tmp_path / "cherry_blossom.toy", tmp_path / "toy.gif", size=(160, 90))
    assert summary["cards"] == 40 and Path(summary["outputs"][0]).stat().st_size > 0


def test_validate_and_the_cli_see_a_registered_format(toy, tmp_path):
    small_export(tmp_path, ["usdc", "toy"])
    findings = validate.validate(tmp_path)
    agree = [f for f in findings if f.check == "formats-agree" and f.asset == "cherry_blossom.toy"]
    assert len(agree) == 1 and agree[0].status == "pass", agree
    assert cli.options.formats_type("usdc, .TOY") == ["usdc", "toy"]
    export_help = cli.build_parser().commands["export"].format_help()
    assert "toy" in export_help


def test_an_unregistered_format_is_refused_with_the_valid_ones(tmp_path):
    valid = "format must be one of glb, gltf, usda, usdc, usdz; got"
    with pytest.raises(argparse.ArgumentTypeError, match=f"{valid} 'toy'"):
        cli.options.formats_type("usdc,toy")
    with pytest.raises(InputError, match=f"{valid} 'usd'"):
        export.export({}, None, tmp_path, formats=["usd"])  # read only: refused before any work
    (tmp_path / "x.toy").write_text("{}")
    with pytest.raises(InputError, match=r"x\.toy: not a file leafusd reads \(want \.usda"):
        render.read_scene(tmp_path / "x.toy")


def test_a_suffix_belongs_to_one_format():
    with pytest.raises(ValueError, match=r"\.glb belongs to 'glb'"):
        exchange.register(exchange.Format("other", (".glb",), "a clash"))
    with pytest.raises(ValueError, match="registered already"):
        exchange.register(exchange.get("usda"))
