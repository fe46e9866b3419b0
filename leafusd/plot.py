"""Plots of features and patterns (matplotlib, off-screen): the paper's Fig. 6 curves and Fig. 5 feature space."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import InputError
from .features import PATTERN_FEATURES, recentre_theta
from .files import atomic, jsonio
from .files.kind import check_input
from .records import check_patterns
from .scene.model import Tracks

#: What a plot can be written as, by the output's suffix.
OUTPUT_SUFFIXES = (".png", ".pdf", ".svg")


def check_output(out: str | Path, *, limit: int) -> Path:
    """The plot's output path, refused unless it ends in one of ``OUTPUT_SUFFIXES``; ``limit`` must be >= 1."""
    out = Path(out)
    if out.suffix.lower() not in OUTPUT_SUFFIXES:
        raise InputError(f"{out}: a plot is written as {', '.join(OUTPUT_SUFFIXES)}; give the output one of those "
                         "suffixes")
    if limit < 1:
        raise InputError(f"limit must be at least 1; got {limit}", parameter="limit")
    return out


LABELS = {"theta": "θ (deg)", "l1": "L1 (px)", "l2": "L2 (px)", "dx": "dx (px/frame)", "dy": "dy (px/frame)"}


def _series(doc: dict) -> tuple[str, list[dict]]:
    if doc.get("format") == "leafusd.patterns":
        return "patterns", doc["patterns"]
    return "sequences", doc["sequences"]


def plot_file(path: str | Path, out: str | Path, *, samples: str | Path | None = None, limit: int = 8) -> None:
    """Draw a features or patterns file to ``out`` (PNG): five feature curves and the (θ, L1, L2) space.

    ``samples`` (a features file) adds the training samples to the feature-space plot of a patterns file.
    """
    check_output(out, limit=limit)
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    doc = _read_any(path)
    kind, series = _series(doc)
    background = _series(_read_any(Path(samples)))[1] if samples else []
    fig = plt.figure(figsize=(15, 8), dpi=100)
    grid = fig.add_gridspec(2, 6)
    colours = plt.cm.viridis(np.linspace(0, 0.9, min(limit, len(series))))
    for j, key in enumerate(PATTERN_FEATURES):
        ax = fig.add_subplot(grid[0, j] if j < 3 else grid[1, j - 3])
        for s, c in zip(series[:limit], colours, strict=False):
            v = recentre_theta(s[key]) if key == "theta" else np.asarray(s[key])
            ax.plot(np.arange(len(v)), v, color=c, lw=1.2, label=s["id"])
        ax.set_title(LABELS[key])
        ax.set_xlabel("neuron" if kind == "patterns" else "frame")
        ax.grid(alpha=0.3)
    ax3 = fig.add_subplot(grid[:, 3:], projection="3d")
    for s in background:
        ax3.scatter(recentre_theta(s["theta"]), s["l1"], s["l2"], s=6, color="0.45", alpha=0.45, lw=0)
    for s, c in zip(series[:limit], colours, strict=False):
        style = {"lw": 1.6} if kind == "patterns" else {"lw": 0.8, "marker": ".", "ms": 3}
        ax3.plot(recentre_theta(s["theta"]), s["l1"], s["l2"], color=c, **style)
    ax3.set_xlabel("θ (deg)")
    ax3.set_ylabel("L1 (px)")
    ax3.set_zlabel("L2 (px)")
    shown = min(limit, len(series))
    title = f"{path.name}: {shown} of {len(series)} {kind}"
    if background:
        title += f" over {len(background)} samples (grey)"
    ax3.set_title(title)
    fig.tight_layout()
    _save(fig, Path(out))


def screen_scale(tracks: Tracks, position: np.ndarray | None = None) -> np.ndarray:
    """What one metre at each of the world positions ``position`` ((L, F, 3) float64, default the tracks') spans on
    the camera's normalised image plane (the frame's half-height is 1): (L, F) float64. A perspective camera
    divides by depth; an orthographic one does not."""
    cam = tracks.camera
    p = tracks.position if position is None else position
    if cam.get("projection") == "orthographic":
        return np.full(p.shape[:-1], 1.0 / cam["half_height"])
    return 1.0 / (-p[..., 2] * np.tan(np.radians(cam["fov"]) / 2.0))


def image_plane(tracks: Tracks, position: np.ndarray | None = None) -> np.ndarray:
    """Project world positions ((L, F, 3) float64, default the tracks') to the camera's normalised image plane.

    Returns (L, F, 2) float64: x in [-aspect, aspect] and y in [-1, 1] inside the frame, y up.
    """
    cam = tracks.camera
    p = tracks.position if position is None else position
    s = screen_scale(tracks, p)
    return np.stack([p[..., 0] * s, (p[..., 1] - cam["position"][1]) * s], axis=-1)


def card_strokes(tracks: Tracks, *, every: int) -> tuple[np.ndarray, np.ndarray]:
    """Each leaf's card as a stroke on the image plane at every ``every``-th frame: its length axis at its real
    screen length and angle. Returns the strokes' ends (L, F', 2, 2) float64 and where they show (L, F') bool."""
    frames = np.arange(0, tracks.frames, every)
    q = tracks.orientation[:, frames]
    w, x, y, z = np.moveaxis(q, -1, 0)
    axis = np.stack([1 - 2 * (y * y + z * z), 2 * (x * y + w * z)], axis=-1)  # the card's local X, seen on screen
    half = 0.5 * tracks.card[tracks.species][:, 0, None] * tracks.scale[:, frames, 0]
    reach = (half * screen_scale(tracks)[:, frames])[..., None] * axis
    centre = image_plane(tracks)[:, frames]
    return np.stack([centre - reach, centre + reach], axis=-2), tracks.visible[:, frames]


def plot_tracks(tracks: Tracks, out: str | Path, *, title: str = "", limit: int = 300) -> None:
    """The paths of the leaves in the image plane, coloured by layer (nearest layer darkest), with each leaf's
    card drawn every second at its real screen size and angle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    xy = image_plane(tracks)
    strokes, stroke_shown = card_strokes(tracks, every=max(1, round(tracks.fps)))
    aspect = tracks.camera["aspect"]
    fig, ax = plt.subplots(figsize=(10, 10 / aspect + 0.8), dpi=100)
    colours = plt.cm.plasma(np.linspace(0.0, 0.85, len(tracks.depths)))
    for i in range(min(limit, len(tracks.ids))):
        live = tracks.visible[i]
        if live.any():
            k = tracks.layer[i]
            ax.plot(xy[i, live, 0], xy[i, live, 1], color=colours[k], lw=0.6, alpha=0.6)
            for (a, b), shown in zip(strokes[i], stroke_shown[i], strict=True):
                if shown:
                    ax.plot([a[0], b[0]], [a[1], b[1]], color=colours[k], lw=2.0, solid_capstyle="butt")
    for k, c in enumerate(colours):
        ax.plot([], [], color=c, lw=2, label=f"layer {k}: depth {tracks.depths[k]:.1f} m, c = "
                                            f"{tracks.coefficients[k]:.2f}")
    ax.set_xlim(-aspect, aspect)
    ax.set_ylim(-1, 1)
    ax.set_aspect("equal")
    ax.set_xlabel("image x (frame half-heights)")
    ax.set_ylabel("image y")
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(title or f"{min(limit, len(tracks.ids))} of {len(tracks.ids)} leaves, {tracks.frames} frames at "
                 f"{tracks.fps:g} fps")
    fig.tight_layout()
    _save(fig, Path(out))


def plot_scene_file(path: str | Path, out: str | Path, *, patterns: str | Path | None = None,
                    limit: int = 300) -> None:
    """Build a scene TOML's tracks from ``patterns`` (default: the patterns file the scene names) and draw their
    paths to ``out`` (PNG) with :func:`plot_tracks`."""
    from .exchange import scenefile
    from .scene import build_tracks

    check_output(out, limit=limit)
    cfg = scenefile.load_scene(path)
    source = patterns or cfg.patterns_file
    if source is None:
        raise InputError(f"{path}: names no patterns file; pass patterns=PATH", parameter="patterns")
    doc = check_patterns(jsonio.read(source, "leafusd.patterns"), source)
    tracks = build_tracks(doc, cfg)
    plot_tracks(tracks, out, title=f"{cfg.name}: {len(tracks.ids)} leaves over {cfg.duration:g} s", limit=limit)


def _save(fig, out: Path) -> None:
    import matplotlib.pyplot as plt

    try:
        with atomic.atomic_path(out) as tmp:
            fig.savefig(tmp)
    finally:
        plt.close(fig)


def _read_any(path: Path) -> dict:
    """A features or patterns file, validated against the schema its format names."""
    try:
        text = check_input(path).read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (UnicodeDecodeError, IsADirectoryError):
        text = None
    fmt = None if text is None else jsonio.parse(text, source=path, what="a features or patterns file").get("format")
    if fmt not in ("leafusd.features", "leafusd.patterns"):
        raise InputError(f"{path}: not a leafusd features or patterns file (format {fmt!r})")
    return jsonio.read(path, fmt)
