"""``leafusd validate``: one command that a CI can run on an export folder.

Each check is a small :class:`Check` with a ``name``, a ``describe()`` and a ``run(folder)`` that collects
:class:`Finding` objects rather than raising (as OpenUSD's complianceChecker rules do):

- one :class:`FormatValidation` per validator that the format registry (:mod:`leafusd.exchange`) names:
  ``usd-validation`` (usd-core's UsdValidation, and the package rules for a .usdz) and ``gltf-validator`` (the
  Khronos glTF-Validator, where Node.js and the ``gltf-validator`` package are found; otherwise the check says
  it was skipped and why);
- :class:`SelfContained`: nothing an asset names (a glTF buffer or image, a USD sublayer, reference, payload or
  texture) lies outside the folder, so the folder can be moved;
- :class:`FormatsAgree`: the compositor renders every asset at every frame (small, ``CHECK_SIZE``), and each
  must match the .usdc's renders frame by frame (PSNR at least ``AGREE_PSNR``);
- :class:`MatchesReference`: with ``--reference``, the renders must match reference renders approved earlier
  (``leafusd render --reference-out``), at their frames and size, by at least ``min_psnr``.

A check's status is ``pass``, ``fail`` or ``skip``; the command exits 1 when any check fails.
"""

from __future__ import annotations

import math
import os
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import exchange
from .compositor import psnr
from .errors import InputError
from .files import confine, image, jsonio
from .files.kind import check_input
from .text import plural

AGREE_PSNR = 45.0
MIN_PSNR = 40.0
CHECK_SIZE = (320, 180)


@dataclass
class Finding:
    check: str
    asset: str
    status: str  # pass, fail, skip
    detail: str = ""
    messages: list[str] = field(default_factory=list)


def assets_in(folder: Path) -> list[Path]:
    """The assets of an export folder: every file with a suffix that an export writes, hidden files aside."""
    suffixes = exchange.asset_suffixes()
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in suffixes and not p.name.startswith("."))


def _why(e: Exception) -> str:
    """What went wrong, for a finding: an InputError says it; anything else is named by its class."""
    return str(e) if isinstance(e, InputError) else f"{type(e).__name__}: {e}"


def _failure(check: str, asset: Path, e: Exception) -> Finding:
    return Finding(check, asset.name, "fail", _why(e))


class Check:
    """One rule over an export folder. ``run`` returns its findings; a broken asset is a finding, not a crash."""

    name = "check"

    def describe(self) -> str:
        raise NotImplementedError

    def run(self, folder: Path) -> list[Finding]:
        raise NotImplementedError


class AssetCheck(Check):
    """A check made of one test per asset (``check_asset``), so that one broken asset does not lose the report
    on the others."""

    def check_asset(self, asset: Path) -> list[Finding]:
        raise NotImplementedError

    def run(self, folder: Path) -> list[Finding]:
        findings = []
        for asset in assets_in(folder):
            try:
                findings += self.check_asset(asset)
            except Exception as e:  # noqa: BLE001 - a finding about this asset
                findings.append(_failure(self.name, asset, e))
        return findings


class FormatValidation(Check):
    """A format's own validator (from the registry) on every asset of its formats, in one call per validator."""

    def __init__(self, name: str, formats: list[exchange.Format]):
        self.name, self.formats = name, formats

    def describe(self) -> str:
        return f"the {self.name} validator on {', '.join(f.suffixes[0] for f in self.formats)} assets"

    def run(self, folder: Path) -> list[Finding]:
        findings = []
        assets = assets_in(folder)
        by_validator: dict[object, tuple[exchange.Format, list[Path]]] = {}
        for fmt in self.formats:
            mine = [a for a in assets if a.suffix.lower() in fmt.suffixes]
            by_validator.setdefault(fmt.validator, (fmt, []))[1].extend(mine)
        for fmt, mine in by_validator.values():
            try:
                reports = list(zip(mine, fmt.validate(mine), strict=True))
            except Exception:  # noqa: BLE001 - the batch broke: one asset at a time, so only the bad one fails
                reports = []
                for a in mine:
                    try:
                        reports += [(a, fmt.validate([a])[0])]
                    except Exception as e:  # noqa: BLE001 - a finding about this asset
                        findings.append(_failure(self.name, a, e))
            findings += [Finding(self.name, a.name, r.status, r.detail, r.messages) for a, r in reports]
        return findings


class SelfContained(AssetCheck):
    """Nothing an asset names lies outside the export folder (the README promises the folder can be moved)."""

    name = "self-contained"

    def describe(self) -> str:
        return "every file an asset names (buffers, images, layers, references, textures) lies inside its folder"

    def check_asset(self, asset: Path) -> list[Finding]:
        found = exchange.for_path(asset).references_outside(asset)
        detail = (f"names {len(found)} files outside {asset.parent}" if found else
                  "names no file outside its folder")
        return [Finding(self.name, asset.name, "fail" if found else "pass", detail, found)]


def format_validations() -> list[FormatValidation]:
    """One check per validator that the registered formats name, in registration order."""
    groups: dict[str, list[exchange.Format]] = {}
    for fmt in exchange.formats():
        if fmt.check and fmt.writer is not None:
            groups.setdefault(fmt.check, []).append(fmt)
    return [FormatValidation(name, fmts) for name, fmts in groups.items()]


class _Renders:
    """Each asset read once and its renders made once, shared by the checks that compare them. A failure to read
    or draw is kept as its message, for the check to report."""

    def __init__(self, *, allow_outside: bool = False):
        self.allow_outside = allow_outside
        self._scenes: dict[Path, object] = {}
        self._done: dict[tuple, np.ndarray | str] = {}

    def scene(self, asset: Path):
        if asset not in self._scenes:
            from . import render

            try:
                self._scenes[asset] = render.read_scene(asset, allow_outside=self.allow_outside)
            except Exception as e:  # noqa: BLE001 - any failure is a finding about this asset, not a crash
                self._scenes[asset] = f"{asset.name}: {e}" if isinstance(e, InputError) else \
                    f"{asset.name}: cannot be read ({type(e).__name__}: {e})"
        return self._scenes[asset]

    def get(self, asset: Path, frames: list[int], size: tuple[int, int]) -> np.ndarray | str:
        key = (asset, tuple(frames), size)
        if key not in self._done:
            from . import render

            scene = self.scene(asset)
            if isinstance(scene, str):
                self._done[key] = scene
            elif bad := [f for f in frames if not 0 <= f < scene.frames]:
                more = f" and {len(bad) - 5:,} more" if len(bad) > 5 else ""
                self._done[key] = f"{asset.name}: frames {bad[:5]}{more} are outside its {scene.frames} frames"
            else:
                try:
                    self._done[key] = render.render_frames(scene, frames, size)
                except Exception as e:  # noqa: BLE001
                    self._done[key] = f"{asset.name}: cannot be drawn ({type(e).__name__}: {e})"
        return self._done[key]


class FormatsAgree(AssetCheck):
    name = "formats-agree"

    def __init__(self, renders: _Renders):
        self.renders = renders

    def describe(self) -> str:
        return (f"every asset renders like the {exchange.reference_suffix()}, frame by frame at "
                f"{CHECK_SIZE[0]}x{CHECK_SIZE[1]} (PSNR at least {AGREE_PSNR:g} dB)")

    def run(self, folder: Path) -> list[Finding]:
        assets = assets_in(folder)
        if not assets:
            return []
        self.first = next((a for a in assets if a.suffix == exchange.reference_suffix()), assets[0])
        scene = self.renders.scene(self.first)
        self.frames = [] if isinstance(scene, str) else list(range(scene.frames))
        # an unreadable reference is its own finding; every other asset then fails against it in check_asset
        first = [Finding(self.name, self.first.name, "fail", scene)] if isinstance(scene, str) else []
        return first + super().run(folder)

    def check_asset(self, asset: Path) -> list[Finding]:
        if asset == self.first:
            return []
        want = self.renders.get(self.first, self.frames, CHECK_SIZE)
        got = self.renders.get(asset, self.frames, CHECK_SIZE)
        if isinstance(want, str) or isinstance(got, str):
            return [Finding(self.name, asset.name, "fail", want if isinstance(want, str) else got)]
        if got.shape != want.shape:
            return [Finding(self.name, asset.name, "fail", f"has {len(got)} frames where {self.first.name} has "
                            f"{len(want)}")]
        scores = [psnr(a, b) for a, b in zip(got, want, strict=True)]
        worst = int(np.argmin(scores))
        return [Finding(self.name, asset.name, "pass" if scores[worst] >= AGREE_PSNR else "fail",
                        f"renders against {self.first.name}, frame by frame ({len(scores)} frames at "
                        f"{CHECK_SIZE[0]}x{CHECK_SIZE[1]}): worst PSNR {_db(scores[worst])} at frame "
                        f"{self.frames[worst]} (at least {AGREE_PSNR:g} dB)")]


class MatchesReference(AssetCheck):
    name = "reference"

    def __init__(self, renders: _Renders, ref_dir: Path, min_psnr: float):
        self.renders, self.ref_dir, self.min_psnr = renders, ref_dir, min_psnr
        self.manifest = jsonio.read(ref_dir / "manifest.json", "leafusd.reference")

    def describe(self) -> str:
        return (f"the asset named by {self.ref_dir / 'manifest.json'} renders like its reference frames (PSNR at "
                f"least {self.min_psnr:g} dB)")

    def run(self, folder: Path) -> list[Finding]:
        findings = super().run(folder)
        if not findings:
            findings.append(Finding(self.name, "-", "fail", f"no asset in {folder} is the reference's "
                                    f"{self.manifest['source']}"))
        return findings

    def check_asset(self, asset: Path) -> list[Finding]:
        m = self.manifest
        if asset.stem != m["name"] and asset.name != m["source"]:
            return []
        size = (m["size"][0], m["size"][1])
        if len(m["files"]) != len(m["frames"]):
            return [Finding(self.name, asset.name, "fail", f"{self.ref_dir / 'manifest.json'} lists {len(m['files'])} "
                            f"files for {len(m['frames'])} frames")]
        if len(set(m["frames"])) != len(m["frames"]):  # each once: the renders then stay within the asset's frames
            twice = next(f for f, n in Counter(m["frames"]).items() if n > 1)
            return [Finding(self.name, asset.name, "fail", f"{self.ref_dir / 'manifest.json'} lists frame {twice} "
                            f"more than once, of {len(m['frames']):,} frames; a reference renders each frame once")]
        got = self.renders.get(asset, m["frames"], size)
        if isinstance(got, str):
            return [Finding(self.name, asset.name, "fail", got)]
        manifest = self.ref_dir / "manifest.json"
        if bad := [f"{f} ({why})" for f in m["files"] if (why := confine.outside(self.ref_dir, f)) is not None]:
            return [Finding(self.name, asset.name, "fail", f"{manifest} names files outside its folder", bad)]
        scores = []
        for img, file in zip(got, m["files"], strict=True):
            want = image.read_rgb(self.ref_dir / file)
            scores.append(psnr(img, want) if want.shape == img.shape else -np.inf)
        worst = min(scores)
        return [Finding(self.name, asset.name, "pass" if worst >= self.min_psnr else "fail",
                        f"against {self.ref_dir} at frames {m['frames']}: worst PSNR {_db(worst)} "
                        f"(at least {self.min_psnr:g} dB)")]


def _db(value: float) -> str:
    return "identical" if value == np.inf else f"{value:.1f} dB"


def checks(*, reference: str | os.PathLike | None = None, min_psnr: float = MIN_PSNR,
           allow_outside: bool = False) -> list[Check]:
    """The checks ``validate`` runs, in order. The renders read nothing outside the folder unless
    ``allow_outside`` (the self-contained check fails on it either way)."""
    renders = _Renders(allow_outside=allow_outside)
    chosen: list[Check] = [*format_validations(), SelfContained(), FormatsAgree(renders)]
    if reference is not None:
        chosen.append(MatchesReference(renders, Path(reference), min_psnr))
    return chosen


def validate(folder: str | os.PathLike, *, reference: str | os.PathLike | None = None,
             min_psnr: float = MIN_PSNR, allow_outside: bool = False) -> list[Finding]:
    """Every check on every asset of an export folder: the findings, asset by asset."""
    if not (math.isfinite(min_psnr) and min_psnr >= 0):
        raise InputError(f"min_psnr must be a finite number of dB, at least 0; got {min_psnr}", parameter="min_psnr")
    folder = check_input(folder, want="folder")
    if not folder.is_dir():
        raise InputError(f"{folder}: no such folder")
    assets = [check_input(a) for a in assets_in(folder)]
    if not assets:
        raise InputError(f"{folder}: holds no {', '.join(exchange.asset_suffixes())} asset")
    _refuse_what_is_no_file(assets)
    root = folder.resolve()
    if not allow_outside and (away := [a for a in assets if not a.resolve().is_relative_to(root)]):
        raise InputError(f"{away[0]}: a symlink to {away[0].resolve()}, outside {folder}; validate reads only the "
                         "export's own files unless allowed (allow_outside=True)", parameter="allow_outside")
    findings = [f for check in checks(reference=reference, min_psnr=min_psnr, allow_outside=allow_outside)
                for f in check.run(folder)]
    order = {a.name: n for n, a in enumerate(assets)}
    return sorted(findings, key=lambda f: order.get(f.asset, len(order)))  # stable: by asset, then by check


def _refuse_what_is_no_file(assets: list[Path]) -> None:
    """A FIFO or a device that a USD asset composes is refused before any check runs (USD would wait on it, or
    read without end); the checks report every other fault of a stage."""
    stages = [a for a in assets if a.suffix.lower() in (".usd", ".usda", ".usdc")]
    if not stages:
        return
    from .exchange.usd_read import not_files

    found = []
    for a in stages:
        try:
            found += not_files(a)
        except InputError:  # a stage USD cannot open: a finding of the checks
            continue
    if found:
        raise InputError(f"{found[0]}; composing it would never end" + (f" (and {len(found) - 1} more)"
                                                                        if len(found) > 1 else ""))


def report_text(findings: list[Finding]) -> str:
    lines = []
    for f in findings:
        lines.append(f"{f.status.upper():4}  {f.check:15} {f.asset}: {f.detail}")
        lines += [f"        {m}" for m in f.messages[:20]]
    failed = sum(f.status == "fail" for f in findings)
    skipped = sum(f.status == "skip" for f in findings)
    lines.append(f"{plural(len(findings), 'check')}: {len(findings) - failed - skipped} passed, {failed} failed, "
                 f"{skipped} skipped")
    return "\n".join(lines)
