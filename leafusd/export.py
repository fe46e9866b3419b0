"""``leafusd export``: from patterns (or features, or videos) to asset files in one folder.

The folder holds ``<name>.usda``, ``<name>.usdc``, ``<name>.usdz``, ``<name>.glb`` and ``<name>.gltf`` (with
``<name>.bin``), with the textures they share under ``textures/``, so the folder can be moved as a whole.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
from pathlib import Path

from .errors import InputError, check_choice
from .exchange import image, jsonio
from .scene import SceneConfig, Tracks, build_tracks
from .sprites import bleed, derive_back, lengthwise

FORMATS = ("usda", "usdc", "usdz", "glb", "gltf")
PACKAGES = {"upm": "a Unity package (package.json, Runtime/ with the .glb and .usdz)"}
INSTANCING = {"xform": "one Xform per leaf", "pointinstancer": "one UsdGeom.PointInstancer",
              "auto": "pointinstancer above AUTO_POINTINSTANCER leaves, else xform"}


def parse_formats(text: str) -> list[str]:
    chosen = [f.strip().lower().lstrip(".") for f in text.split(",") if f.strip()]
    for f in chosen:
        check_choice("--format", f, FORMATS)
    if not chosen:
        raise InputError("--format names no format")
    return chosen


def load_input(path: str | Path, *, seed: int = 0) -> dict:
    """A patterns document from a patterns file, a features file (learned with the defaults) or videos."""
    from . import learn

    p = Path(path)
    if p.is_file() and p.suffix.lower() == ".json":
        try:
            fmt = json.loads(p.read_text(encoding="utf-8")).get("format")
        except (json.JSONDecodeError, UnicodeDecodeError, AttributeError):
            raise InputError(f"{p}: not a leafusd patterns or features file (not valid JSON)") from None
        if fmt == "leafusd.patterns":
            return jsonio.read(p, "leafusd.patterns")
        if fmt == "leafusd.features":
            return learn.learn(jsonio.read(p, "leafusd.features"), seed=seed, source=str(p))
        raise InputError(f"{p}: not a leafusd patterns or features file (format {fmt!r})")
    from .extract import extract

    doc = extract([p])
    if not doc["sequences"]:
        reasons = "; ".join(f"{r['source']}: {r['reason']}" for r in doc["rejected"])
        raise InputError(f"{p}: no usable sequence to learn from ({reasons})")
    return learn.learn(doc, seed=seed, source=str(p))


def _writable(out: Path, outputs: list[Path], force: bool) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{out}: cannot create the output folder ({e.strerror})") from None
    if not os.access(out, os.W_OK):
        raise InputError(f"{out}: the output folder is not writable")
    existing = [str(p.relative_to(out)) for p in outputs if p.exists()]
    if existing and not force:
        raise InputError(f"{out}: already holds {', '.join(existing)}; pass --force to overwrite")


def textures(cfg: SceneConfig, out: Path) -> tuple[list[str], list[tuple[str, str]], tuple[str, float] | None]:
    """Write every species' front and back textures (deriving missing backs) and the plate under textures/."""
    names, pairs = [], []
    for sp in cfg.species:
        upright = image.read_rgba(sp.sprite)
        back = image.read_rgba(sp.sprite_back) if sp.sprite_back else derive_back(upright)
        front, back = bleed(lengthwise(upright)), bleed(lengthwise(back))
        safe = "".join(c if c.isalnum() or c in "_-" else "_" for c in sp.name)
        names.append(safe)
        rel = (f"textures/{safe}_front.png", f"textures/{safe}_back.png")
        image.write_png(out / rel[0], front, compression=9)
        image.write_png(out / rel[1], back, compression=9)
        pairs.append(rel)
    plate = None
    if cfg.background is not None:
        bg = image.read_rgb(cfg.background)
        image.write_png(out / "textures" / "background.png", bg, compression=9)
        plate = ("textures/background.png", bg.shape[1] / bg.shape[0])
    return names, pairs, plate


def export(
    patterns: dict, cfg: SceneConfig, out_dir: str | Path, *, formats: list[str], name: str | None = None,
    instancing: str = "auto", force: bool = False, package: str | None = None, progress=None,
) -> dict:
    """Build the scene's tracks and write the requested formats into ``out_dir``. Returns a summary."""
    from .exchange import gltf, usd

    check_choice("--instancing", instancing, INSTANCING)
    if package is not None:
        check_choice("--package", package, PACKAGES)
    name = name or cfg.name
    if not name or name in (".", "..") or any(c in name for c in '/\\:') or name.startswith("."):
        raise InputError(f"--name {name!r}: a file name stem, without folders (no /, \\, : or leading .)")
    out = Path(out_dir)
    safe = ["".join(c if c.isalnum() or c in "_-" else "_" for c in sp.name) for sp in cfg.species]
    shared = [out / "textures" / f"{n}_{side}.png" for n in safe for side in ("front", "back")]
    if cfg.background is not None:
        shared.append(out / "textures" / "background.png")
    outputs = [out / f"{name}.{f}" for f in formats] + ([out / f"{name}.bin"] if "gltf" in formats else [])
    if package == "upm":
        from .exchange import upm

        if "glb" not in formats:
            raise InputError("--package upm needs the .glb: add glb to --format")
        outputs.append(out / upm.package_name(name))
    _writable(out, outputs + shared, force)
    tracks: Tracks = build_tracks(patterns, cfg)
    mode = instancing
    if mode == "auto":
        mode = "pointinstancer" if len(tracks.ids) > usd.AUTO_POINTINSTANCER else "xform"
    species, pairs, plate = textures(cfg, out)
    written = []
    steps = [f for f in FORMATS if f in formats]
    for n, f in enumerate(steps, 1):
        target = out / f"{name}.{f}"
        if f in gltf.FORMATS:
            gltf.write_gltf(target, tracks, species=species, textures=pairs, folder=out, background=plate, name=name)
        elif f == "usdz":  # ARKit: the Xform form, packaged from a .usdc in a scratch folder beside the textures
            scratch = Path(tempfile.mkdtemp(prefix=".usdz-", dir=out))
            try:
                src = scratch / f"{name}.usdc"
                up = [(f"../{a}", f"../{b}") for a, b in pairs]
                usd.write_stage(src, tracks, species=species, textures=up, name=name, instancing="xform",
                                background=(f"../{plate[0]}", plate[1]) if plate else None)
                usd.write_usdz(src, target)
            finally:
                shutil.rmtree(scratch, ignore_errors=True)
        else:
            usd.write_stage(target, tracks, species=species, textures=pairs, background=plate, instancing=mode,
                            name=name)
        written.append(str(target))
        if progress:
            progress(n, len(steps))
    if package == "upm":
        assets = [Path(f) for f in written if Path(f).suffix in (".glb", ".usdz")]
        written.append(str(upm.write_package(out, name, assets, leaves=len(tracks.ids), frames=tracks.frames,
                                              fps=tracks.fps)))
    return {"name": name, "folder": str(out), "files": written, "leaves": len(tracks.ids), "frames": tracks.frames,
            "fps": tracks.fps, "instancing": mode, "tracks": tracks}
