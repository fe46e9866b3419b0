"""``leafusd export``: from patterns (or features, or videos) to asset files in one folder.

The folder holds ``<name>.<suffix>`` for each format chosen from the registry (:mod:`leafusd.exchange`; by
default ``.usda``, ``.usdc``, ``.usdz``, ``.glb`` and ``.gltf`` with ``<name>.bin``), with the textures they share
under ``textures/``, so the folder can be moved as a whole. The names and paths are the
:class:`~leafusd.exchange.layout.ExportLayout`'s, worked out once and handed to every writer.
"""

from __future__ import annotations

import os
import shutil
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from . import exchange
from . import viewer as _viewer
from .choices import PACKAGES
from .errors import InputError, check_choice
from .exchange.layout import AssetNames, ExportLayout, check_stem
from .files import atomic, image, jsonio, publish
from .files.kind import check_input
from .records import check_patterns
from .scene import SceneConfig, Tracks, build_tracks
from .sprites import bleed, derive_back, lengthwise


def load_input(path: str | Path, *, seed: int = 0) -> dict:
    """A patterns document from a patterns file, a features file (learned with the defaults) or videos, once
    it is known to make a fall (:func:`leafusd.features.check_patterns`); errors name ``path``."""
    try:
        doc, learned = _load_input(Path(path), seed=seed)
        if learned:
            check_patterns(doc, f"{path} (the patterns learned from it)")
        return doc
    except InputError as e:
        e.parameter = None  # a parameter of extract's or learn's, which are not export's own options
        raise


def _load_input(p: Path, *, seed: int) -> tuple[dict, bool]:
    """The patterns, and whether they were learned here."""
    from . import learn

    check_input(p, want="file or folder")
    if p.is_file() and p.suffix.lower() == ".json":
        fmt = jsonio.read_document(p, what="a leafusd patterns or features file",
                                   expected="leafusd patterns or features JSON").get("format")
        if fmt == "leafusd.patterns":
            return check_patterns(jsonio.read(p, "leafusd.patterns"), p), False
        if fmt == "leafusd.features":
            doc = jsonio.read(p, "leafusd.features")
            return learn.learn(doc, seed=seed, source=str(p), subset=min(3, max(1, len(doc["sequences"])))), True
        raise InputError(f"{p}: not a leafusd patterns or features file (format {fmt!r})")
    from .extract import extract

    doc = extract([p])
    if not doc["sequences"]:
        reasons = "; ".join(f"{r['source']}: {r['reason']}" for r in doc["rejected"])
        raise InputError(f"{p}: no usable sequence to learn from ({reasons})")
    # few clips learn from what there is (learn's default subset is 3 sequences a network)
    return learn.learn(doc, seed=seed, source=str(p), subset=min(3, len(doc["sequences"]))), True


def _writable(out: Path, outputs: list[Path], force: bool) -> None:
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"{out}: cannot create the output folder ({e.strerror})") from None
    if not os.access(out, os.W_OK):
        raise InputError(f"{out}: the output folder is not writable")
    publish.refuse_filled(out, [str(p.relative_to(out)) for p in outputs if p.exists()], force=force,
                          remedy="pass force=True to overwrite")


def write_textures(cfg: SceneConfig, names: AssetNames, out: Path) -> float | None:
    """Write every species' front and back textures (deriving missing backs) and the plate where ``names`` puts
    them. Returns the plate's width / height, or None without one."""
    for sp, (front_path, back_path) in zip(cfg.species, names.textures, strict=True):
        upright = image.read_rgba(sp.sprite)
        back = image.read_rgba(sp.sprite_back) if sp.sprite_back else derive_back(upright)
        image.write_png(out / front_path, bleed(lengthwise(upright)), compression=9)
        image.write_png(out / back_path, bleed(lengthwise(back)), compression=9)
    if names.background is None:
        return None
    bg = image.read_rgb(cfg.background)
    image.write_png(out / names.background, bg, compression=9)
    return bg.shape[1] / bg.shape[0]


def export(
    patterns: dict, cfg: SceneConfig, out_dir: str | Path, *, formats: list[str], name: str | None = None,
    instancing: str = "auto", force: bool = False, package: str | None = None, viewer: bool = False, progress=None,
    split: int | None = None,
) -> dict:
    """Build the scene's tracks and write the requested formats into ``out_dir``. Returns a summary.

    ``formats`` are registry names (:func:`leafusd.exchange.writable`); they are written in the registry's order.
    ``viewer`` also writes ``viewer.html`` and its assets (``viewer/``, :mod:`leafusd.viewer`), playing the .glb
    (or the .gltf), so that any static server shows the export; a Unity package leaves them out.

    ``split`` N (2 or more) also writes ``<name>_part<k>.glb`` for k = 1..N: the leaves in N runs of about equal
    size, each part a whole scene (camera, plate) with its own animation, so that each stays within what Godot 3
    animates at once (:data:`~leafusd.exchange.gltf_write.ENGINE_NODE_LIMIT` nodes). The summary's ``warnings``
    say when a glTF animation would animate more.
    """
    plan = _plan(cfg, formats=formats, name=name, instancing=instancing, package=package, viewer=viewer,
                 split=split)
    out = Path(out_dir)
    outputs = [out / file for file in plan.outputs]
    _writable(out, [], force)  # the folder exists and can be written; what it holds is checked under the lock
    with _locked(out):
        _writable(out, outputs + [out / t for t in plan.names.texture_files()], force)
        _clean_leftovers(out, outputs + [out / f for f in _viewer.files()])
        tracks: Tracks = build_tracks(patterns, cfg)
        with publish.publishing(out, whole=plan.whole, inner_prefix=STAGING_PREFIX) as staging:
            layout = ExportLayout.of(tracks, plan.names, folder=staging,
                                     plate_aspect=write_textures(cfg, plan.names, staging), instancing=instancing)
            written = _write_outputs(staging, layout, plan, tracks, progress=progress)
    files = [str(out / f.relative_to(staging)) for f in written]
    return {"name": plan.names.name, "folder": str(out), "files": files, "leaves": len(tracks.ids),
            "frames": tracks.frames, "fps": tracks.fps, "instancing": layout.instancing,
            "warnings": _engine_warnings(plan, tracks), "tracks": tracks}


@dataclass(frozen=True)
class _Plan:
    """What an export writes, worked out (and its options checked) before any work."""

    names: AssetNames
    steps: list  # the chosen formats, in the registry's order
    parts: list  # the leaf indices of each part of a split glTF export ([] without split)
    split: bool
    package: str | None
    model: str | None  # the file the viewer plays, or None without a viewer
    outputs: list[str]  # every file written but the textures, relative to the output folder
    whole: list[str]  # the folders that replace the old ones at their place whole, not merged into them


def _plan(cfg: SceneConfig, *, formats: list[str], name: str | None, instancing: str, package: str | None,
          viewer: bool, split: int | None) -> _Plan:
    """Check :func:`export`'s options, in the order it always has, and list the files it will write."""
    from .exchange.layout import resolve_instancing

    chosen = [exchange.get(f) for f in formats]
    if not chosen:
        raise InputError("formats names no format", parameter="formats")
    resolve_instancing(instancing, 0)  # refuse a bad option before any work
    if package is not None:
        check_choice("package", package, PACKAGES)
    names = AssetNames.of(cfg, check_stem(name) if name is not None else None)
    steps = [f for f in exchange.formats() if f in chosen]
    outputs = [file for f in steps for file in f.files(names.name)]
    parts = _split_parts(split, cfg.leaves)
    outputs += [f"{names.name}_part{k + 1}.glb" for k in range(len(parts) if split else 0)]
    if package == "upm":
        from .exchange import upm

        if "glb" not in [f.name for f in steps]:
            raise InputError("a Unity package needs the .glb: add glb to formats=LIST", parameter="formats")
        outputs.append(upm.package_name(names.name))
    whole = [upm.package_name(names.name)] if package == "upm" else []
    model = None
    if viewer:
        model = next((file for f in steps for file in f.files(names.name)
                      if Path(file).suffix in _viewer.MODEL_SUFFIXES), None)
        if model is None:
            raise InputError("the viewer plays a .glb or a .gltf: add glb to formats=LIST", parameter="formats")
        outputs += _viewer.files()
    return _Plan(names=names, steps=steps, parts=parts, split=bool(split), package=package, model=model,
                 outputs=outputs, whole=whole)


def _write_outputs(staging: Path, layout: ExportLayout, plan: _Plan, tracks: Tracks, *, progress) -> list[Path]:
    """Write every planned output into ``staging``: each format, the split parts, the viewer and the package.
    Returns what was written (a folder stands for what it holds)."""
    written = []
    for n, fmt in enumerate(plan.steps, 1):
        target = staging / fmt.files(plan.names.name)[0]
        fmt.write(target, layout)
        written.append(target)
        if progress:
            progress(n, len(plan.steps))
    if plan.split:
        from .exchange import gltf_write
        for k, leaves in enumerate(plan.parts):
            target = staging / f"{plan.names.name}_part{k + 1}.glb"
            gltf_write.write_gltf(target, layout.part(leaves))
            written.append(target)
    if plan.model is not None:
        page = _viewer.write(staging, plan.model)[0]
        written += [page, staging / _viewer.ASSET_DIR]  # the page, and the folder of its assets
    if plan.package == "upm":
        from .exchange import upm

        assets = [f for f in written if f.suffix in (".glb", ".usdz")]
        written.append(upm.write_package(staging, plan.names.name, assets, leaves=len(tracks.ids),
                                         frames=tracks.frames, fps=tracks.fps))
    return written


def _engine_warnings(plan: _Plan, tracks: Tracks) -> list[str]:
    """What the summary warns of a glTF animation that animates more nodes than an engine plays at once."""
    if not (plan.split or any(f.name in ("glb", "gltf") for f in plan.steps)):
        return []
    from .exchange.gltf_write import engine_warnings
    return engine_warnings(max(len(p) for p in plan.parts) if plan.split else len(tracks.ids))


def _split_parts(split: int | None, leaves: int) -> list:
    """The leaf indices of each part of a split glTF export: ``split`` runs of about equal size."""
    if split is None:
        return []
    if isinstance(split, bool) or not isinstance(split, int) or not 2 <= split <= max(2, leaves):
        raise InputError(f"split: {split!r} parts; a split export writes from 2 to as many parts as there are "
                         f"leaves ({leaves})", parameter="split")
    import numpy as np
    return np.array_split(np.arange(leaves), split)


#: The hidden folder an export is built in inside its target, where it cannot be built beside it (see
#: :mod:`leafusd.files.publish`).
STAGING_PREFIX = ".leafusd-export-"
#: The scratch folder of the .usdz writer (:func:`leafusd.exchange.usd_write.write_usdz_asset`).
USDZ_SCRATCH_PREFIX = ".usdz-"


#: The lock file an export holds in its target folder while it writes (removed when it is released).
EXPORT_LOCK = ".leafusd-export.lock"


@contextmanager
def _locked(out: Path):
    """Hold an exclusive lock on the output folder (``filelock`` on :data:`EXPORT_LOCK` in it), so that a second
    export into it refuses instead of mixing two sets."""
    from filelock import FileLock, Timeout

    lock = FileLock(Path(os.path.abspath(out)) / EXPORT_LOCK)  # "-o .": the path, not the folder swapped out
    try:
        lock.acquire(blocking=False)
    except Timeout:
        raise InputError(f"{out}: another leafusd export is writing into this folder; wait for it to finish, "
                         "or export elsewhere") from None
    try:
        yield
    finally:
        atomic.release(lock)


def _clean_leftovers(out: Path, outputs: list[Path]) -> None:
    """Remove what a killed export (of this version or an earlier one) left in ``out``: .usdz scratch folders (the
    prefix and mkdtemp's random part) and the writers' temporary files of ``outputs`` that no live writer holds
    (:func:`~leafusd.files.atomic.remove_stale`); :func:`~leafusd.files.publish.publishing` removes the staging
    folders. Nothing else, however like them a user's file is named."""
    for entry in out.iterdir():
        if (atomic.made_by_tempfile(entry.name, USDZ_SCRATCH_PREFIX)
                and entry.is_dir() and not entry.is_symlink()):
            shutil.rmtree(entry, ignore_errors=True)
    atomic.remove_stale(outputs)
