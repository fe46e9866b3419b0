"""Regenerate the README's pictures from synthesized footage: python docs/figures.py"""

from __future__ import annotations

import tempfile
from pathlib import Path

import cv2
import numpy as np

from leafusd import extract, synth
from leafusd.files import video

HERE = Path(__file__).resolve().parent


def footage_strip(out: Path, *, seed: int = 3) -> None:
    """Four frames of one synthesized clip, with the extracted centroid path and principal-axis rectangle."""
    with tempfile.TemporaryDirectory() as tmp:
        synth.synthesize(tmp, clips=1, seed=seed)
        clip = video.read_clip(Path(tmp) / "clip_000.mp4")
        seq = extract.extract([Path(tmp)])["sequences"][0]
    n = len(seq["frames"])
    picks = np.linspace(0, n - 1, 4).round().astype(int)
    tiles = []
    for k in picks:
        img = cv2.cvtColor(clip.frames[seq["frames"][k]], cv2.COLOR_RGB2BGR).copy()
        path = np.c_[seq["cx"][: k + 1], seq["cy"][: k + 1]]
        cv2.polylines(img, [np.round(path * 4).astype(np.int32)], False, (90, 220, 255), 1, cv2.LINE_AA, shift=2)
        t = np.radians(seq["theta"][k])
        box = cv2.boxPoints(((seq["cx"][k] - 0.5, seq["cy"][k] - 0.5), (seq["l1"][k], seq["l2"][k]),
                             -np.degrees(t)))
        cv2.polylines(img, [np.round(box * 4).astype(np.int32)], True, (255, 255, 255), 1, cv2.LINE_AA, shift=2)
        cv2.putText(img, f"frame {seq['frames'][k]}  theta {seq['theta'][k]:.1f}", (8, 20),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.5, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(img)
    strip = np.concatenate(tiles, axis=1)
    strip = cv2.resize(strip, (strip.shape[1] // 2, strip.shape[0] // 2), interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(out), strip)


def overlay_figure(out: Path, *, seed: int = 8) -> None:
    """Three frames of `leafusd extract --overlay` on a clip with every real condition, cropped to the leaf."""
    with tempfile.TemporaryDirectory() as tmp:
        synth.synthesize(Path(tmp) / "clip", clips=1, seed=seed, conditions="real")
        doc = extract.extract([Path(tmp) / "clip"], overlay=Path(tmp) / "overlay")
        frames = video.read_clip(Path(tmp) / "overlay" / "clip_000.mp4").frames
    seq = doc["sequences"][0]
    n = len(seq["frames"])
    tiles = []
    for k in np.linspace(4, n - 5, 3).round().astype(int):
        f, cx, cy = seq["frames"][k], seq["cx"][k], seq["cy"][k]
        h, w = frames.shape[1:3]
        x0, y0 = int(np.clip(cx - 80, 0, w - 160)), int(np.clip(cy - 70, 0, h - 140))
        tile = cv2.cvtColor(frames[f, y0:y0 + 140, x0:x0 + 160], cv2.COLOR_RGB2BGR)
        tile = cv2.resize(tile, (320, 280), interpolation=cv2.INTER_NEAREST)
        cv2.putText(tile, f"frame {f}  l1 {seq['l1'][k]:.1f}  l2 {seq['l2'][k]:.1f}", (6, 272),
                    cv2.FONT_HERSHEY_SIMPLEX, 0.45, (255, 255, 255), 1, cv2.LINE_AA)
        tiles.append(tile)
    cv2.imwrite(str(out), np.concatenate(tiles, axis=1))


def patterns_figure(out: Path, *, seed: int = 5) -> None:
    """Patterns learned from 30 synthesized falls, over their samples (the README's Fig. 5/6 picture)."""
    from leafusd import learn
    from leafusd.files import jsonio
    from leafusd.plot import plot_file

    with tempfile.TemporaryDirectory() as tmp:
        features = synth.truth_features(clips=30, seed=seed)
        jsonio.write(Path(tmp) / "features.json", features, "leafusd.features")
        jsonio.write(Path(tmp) / "patterns.json", learn.learn(features, seed=seed), "leafusd.patterns")
        plot_file(Path(tmp) / "patterns.json", out, samples=Path(tmp) / "features.json", limit=8)


def tracks_figure(out: Path) -> None:
    """The sample autumn scene's leaf paths in the image plane, coloured by layer."""
    from leafusd.exchange import scenefile
    from leafusd.files import jsonio
    from leafusd.plot import plot_tracks
    from leafusd.scene import build_tracks

    samples = HERE.parent / "samples"
    cfg = scenefile.load_scene(samples / "scenes" / "autumn_street.toml")
    tracks = build_tracks(jsonio.read(samples / "patterns" / "maple.json", "leafusd.patterns"), cfg)
    plot_tracks(tracks, out, title=f"{cfg.name}: 150 of {len(tracks.ids)} leaves over {cfg.duration:g} s", limit=150)


def compositor_figures(png: Path, gif: Path) -> None:
    """The sample autumn scene exported as .glb and drawn by the reference compositor: frame 120 at 960x540, and a
    preview GIF of the first 4 s (`leafusd render`, which keeps every other frame at 480 px wide)."""
    from leafusd import export, render
    from leafusd.exchange import scenefile
    from leafusd.files import jsonio

    samples = HERE.parent / "samples"
    cfg = scenefile.load_scene(samples / "scenes" / "autumn_street.toml")
    with tempfile.TemporaryDirectory() as tmp:
        export.export(jsonio.read(samples / "patterns" / "maple.json", "leafusd.patterns"), cfg, tmp,
                      formats=["glb"])
        glb = Path(tmp) / "autumn_street.glb"
        render.render(glb, Path(tmp) / "frame", frames=range(120, 121), size=(960, 540))
        cv2.imwrite(str(png), cv2.imread(str(Path(tmp) / "frame" / "frame_00120.png")))
        render.render(glb, gif, frames=range(120), size=(480, 270))


def layer_mode_figure(out: Path, layer_mode: str, *, frame: int = 120) -> None:
    """One frame of the sample autumn scene in a layer mode, drawn by the reference compositor twice: through the
    exported camera (left), and from a camera turned 50° to the side (right), where the layers' depths and the
    cards' world sizes show. The plate is left out, so the second view sees every layer."""
    import dataclasses

    from leafusd import export, render
    from leafusd.compositor import Compositor
    from leafusd.exchange import scenefile
    from leafusd.files import jsonio
    from leafusd.renderscene import Camera

    samples = HERE.parent / "samples"
    cfg = scenefile.load_scene(samples / "scenes" / "autumn_street.toml")
    cfg.layer_mode, cfg.background = layer_mode, None
    size = (640, 360)
    with tempfile.TemporaryDirectory() as tmp:
        export.export(jsonio.read(samples / "patterns" / "maple.json", "leafusd.patterns"), cfg, tmp,
                      formats=["glb"])
        scene = render.read_scene(Path(tmp) / "autumn_street.glb")
    shot = Compositor(scene, size).render(frame)
    # turned 50° about Y, 3.5 m from the middle of the layers: the cards still face it, the depths open up
    turn, target = np.radians(50.0), np.array([0.0, cfg.camera_height, -0.5 * (cfg.depths[0] + cfg.depths[-1])])
    side = np.eye(4)
    side[:3, :3] = [[np.cos(turn), 0, np.sin(turn)], [0, 1, 0], [-np.sin(turn), 0, np.cos(turn)]]
    side[:3, 3] = target + 3.5 * side[:3, 2]
    aside = Compositor(dataclasses.replace(scene, camera=Camera(world=side, fov=60.0, aspect=16 / 9)),
                       size).render(frame)
    for img, label in ((shot, f"{layer_mode}: through the exported camera"), (aside, "the same frame, turned 50 deg")):
        cv2.putText(img, label, (12, size[1] - 14), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 1, cv2.LINE_AA)
    gap = np.full((size[1], 8, 3), 255, np.uint8)
    cv2.imwrite(str(out), cv2.cvtColor(np.hstack([shot, gap, aside]), cv2.COLOR_RGB2BGR))


if __name__ == "__main__":
    (HERE / "images").mkdir(exist_ok=True)
    footage_strip(HERE / "images" / "footage.png")
    overlay_figure(HERE / "images" / "extract_overlay.png")
    patterns_figure(HERE / "images" / "patterns.png")
    tracks_figure(HERE / "images" / "tracks.png")
    compositor_figures(HERE / "images" / "compositor_autumn_street.png", HERE / "images" / "autumn_street.gif")
    for mode in ("perspective", "flat"):
        layer_mode_figure(HERE / "images" / f"layers_{mode}.png", mode)
