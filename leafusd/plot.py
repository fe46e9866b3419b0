"""Plots of features and patterns (matplotlib, off-screen): the paper's Fig. 6 curves and Fig. 5 feature space."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .errors import InputError
from .exchange import jsonio

LABELS = {"theta": "θ (deg)", "l1": "L1 (px)", "l2": "L2 (px)", "dx": "dx (px/frame)", "dy": "dy (px/frame)"}


def _series(doc: dict) -> tuple[str, list[dict]]:
    if doc.get("format") == "leafusd.patterns":
        return "patterns", doc["patterns"]
    return "sequences", doc["sequences"]


def _recentred_theta(values) -> np.ndarray:
    t = np.asarray(values, dtype=np.float64)
    return t - 180.0 * np.ceil((t.mean() - 90.0) / 180.0)


def plot_file(path: str | Path, out: str | Path, *, samples: str | Path | None = None, limit: int = 8) -> None:
    """Draw a features or patterns file to ``out`` (PNG): five feature curves and the (θ, L1, L2) space.

    ``samples`` (a features file) adds the training samples to the feature-space plot of a patterns file.
    """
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
    for j, key in enumerate(("theta", "l1", "l2", "dx", "dy")):
        ax = fig.add_subplot(grid[0, j] if j < 3 else grid[1, j - 3])
        for s, c in zip(series[:limit], colours, strict=False):
            v = _recentred_theta(s[key]) if key == "theta" else np.asarray(s[key])
            ax.plot(np.arange(len(v)), v, color=c, lw=1.2, label=s["id"])
        ax.set_title(LABELS[key])
        ax.set_xlabel("neuron" if kind == "patterns" else "frame")
        ax.grid(alpha=0.3)
    ax3 = fig.add_subplot(grid[:, 3:], projection="3d")
    for s in background:
        ax3.scatter(_recentred_theta(s["theta"]), s["l1"], s["l2"], s=6, color="0.45", alpha=0.45, lw=0)
    for s, c in zip(series[:limit], colours, strict=False):
        style = {"lw": 1.6} if kind == "patterns" else {"lw": 0.8, "marker": ".", "ms": 3}
        ax3.plot(_recentred_theta(s["theta"]), s["l1"], s["l2"], color=c, **style)
    ax3.set_xlabel("θ (deg)")
    ax3.set_ylabel("L1 (px)")
    ax3.set_zlabel("L2 (px)")
    shown = min(limit, len(series))
    title = f"{path.name}: {shown} of {len(series)} {kind}"
    if background:
        title += f" over {len(background)} samples (grey)"
    ax3.set_title(title)
    fig.tight_layout()
    out = Path(out)
    tmp = out.with_name(f".{out.stem}.tmp{out.suffix}")
    try:
        fig.savefig(tmp)
        jsonio.finish_temp(tmp, out)
    finally:
        plt.close(fig)
        tmp.unlink(missing_ok=True)


def _read_any(path: Path) -> dict:
    """A features or patterns file, validated against the schema its format names."""
    import json

    try:
        head = json.loads(path.read_text(encoding="utf-8"))
        fmt = head.get("format") if isinstance(head, dict) else None
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except (json.JSONDecodeError, UnicodeDecodeError, IsADirectoryError):
        fmt = None
    if fmt not in ("leafusd.features", "leafusd.patterns"):
        raise InputError(f"{path}: not a leafusd features or patterns file (format {fmt!r})")
    return jsonio.read(path, fmt)
