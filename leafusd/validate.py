"""``leafusd validate``: one command that a CI can run on an export folder.

For every asset in the folder it runs the checks that apply, each a small class that collects findings rather
than raising (as OpenUSD's complianceChecker rules do):

- :class:`UsdValidation`: usd-core's UsdValidation framework (and the package rules for a .usdz);
- :class:`KhronosValidation`: the Khronos glTF-Validator, where Node.js and the ``gltf-validator`` package are
  found; otherwise the check says it was skipped and why;
- :class:`FormatsAgree`: the compositor renders every asset at every frame (small, ``CHECK_SIZE``), and each
  must match the .usdc's renders frame by frame (PSNR at least ``AGREE_PSNR``);
- :class:`MatchesReference`: with ``--reference``, the renders must match reference renders approved earlier
  (``leafusd render --reference-out``), at their frames and size, by at least ``min_psnr``.

A check's status is ``pass``, ``fail`` or ``skip``; the command exits 1 when any check fails.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from .compositor import psnr
from .errors import InputError
from .exchange import image, jsonio

ASSET_SUFFIXES = (".usda", ".usdc", ".usdz", ".glb", ".gltf")
AGREE_PSNR = 45.0
MIN_PSNR = 40.0
CHECK_SIZE = (320, 180)
VALIDATOR_HINT = ("the Khronos glTF-Validator needs Node.js and the npm package gltf-validator: `npm install "
                  "gltf-validator` and set LEAFUSD_NODE_MODULES to the node_modules folder")


@dataclass
class Finding:
    check: str
    asset: str
    status: str  # pass, fail, skip
    detail: str = ""
    messages: list[str] = field(default_factory=list)


def node_modules() -> Path | None:
    """Where ``gltf-validator`` is installed: $LEAFUSD_NODE_MODULES, a source checkout's tests/interop, or npm's
    global root."""
    candidates = []
    if os.environ.get("LEAFUSD_NODE_MODULES"):
        candidates.append(Path(os.environ["LEAFUSD_NODE_MODULES"]))
    candidates.append(Path(__file__).resolve().parent.parent / "tests" / "interop" / "node_modules")
    if shutil.which("npm"):
        r = subprocess.run(["npm", "root", "-g"], capture_output=True, text=True)
        if r.returncode == 0 and r.stdout.strip():
            candidates.append(Path(r.stdout.strip()))
    return next((c for c in candidates if (c / "gltf-validator").is_dir()), None)


def gltf_reports(paths: list[Path]) -> list[dict]:
    """The Khronos validator's JSON report of each glTF file. Raises InputError when it cannot run."""
    modules = node_modules()
    if shutil.which("node") is None or modules is None:
        raise InputError(VALIDATOR_HINT)
    script = resources.files("leafusd") / "data" / "gltf_validate.cjs"
    r = subprocess.run(["node", str(script), *map(str, paths)], capture_output=True, text=True,
                       env={**os.environ, "NODE_PATH": str(modules)})
    if r.returncode != 0:
        raise InputError(f"the glTF-Validator failed: {r.stderr.strip()[-500:]}")
    return [json.loads(line) for line in r.stdout.splitlines()]


class UsdValidation:
    name = "usd-validation"

    def run(self, asset: Path, findings: list[Finding]) -> None:
        if asset.suffix.lower() not in (".usda", ".usdc", ".usdz"):
            return
        from .exchange import usd

        errors = usd.validate(asset)
        findings.append(Finding(self.name, asset.name, "fail" if errors else "pass",
                                f"{len(errors)} errors from {usd.validator_count(usdz=asset.suffix == '.usdz')} "
                                "validators", errors))


class KhronosValidation:
    name = "gltf-validator"

    def __init__(self):
        self._reports: dict[str, dict] = {}
        self._skip: str | None = None

    def prepare(self, assets: list[Path]) -> None:
        gltfs = [a for a in assets if a.suffix.lower() in (".glb", ".gltf")]
        if not gltfs:
            return
        try:
            for a, rep in zip(gltfs, gltf_reports(gltfs), strict=True):
                self._reports[a.name] = rep
        except InputError as e:
            self._skip = str(e)

    def run(self, asset: Path, findings: list[Finding]) -> None:
        if asset.suffix.lower() not in (".glb", ".gltf"):
            return
        if self._skip:
            findings.append(Finding(self.name, asset.name, "skip", self._skip))
            return
        report = self._reports[asset.name]
        if "error" in report:  # the validator could not read this file at all
            findings.append(Finding(self.name, asset.name, "fail", f"the validator cannot read it: {report['error']}"))
            return
        issues = report["issues"]
        bad = [f"{m['code']}: {m['message']} ({m.get('pointer', '')})" for m in issues["messages"]
               if m["severity"] <= 1]
        status = "fail" if issues["numErrors"] or issues["numWarnings"] else "pass"
        findings.append(Finding(self.name, asset.name, status,
                                f"{issues['numErrors']} errors, {issues['numWarnings']} warnings", bad))


class _Renders:
    """Each asset read once and its renders made once, shared by the checks that compare them. A failure to read
    or draw is kept as its message, for the check to report."""

    def __init__(self):
        self._scenes: dict[Path, object] = {}
        self._done: dict[tuple, np.ndarray | str] = {}

    def scene(self, asset: Path):
        if asset not in self._scenes:
            from . import render

            try:
                self._scenes[asset] = render.read_scene(asset)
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
                self._done[key] = f"{asset.name}: frames {bad} are outside its {scene.frames} frames"
            else:
                try:
                    self._done[key] = render.render_frames(scene, frames, size)
                except Exception as e:  # noqa: BLE001
                    self._done[key] = f"{asset.name}: cannot be drawn ({type(e).__name__}: {e})"
        return self._done[key]


class FormatsAgree:
    name = "formats-agree"

    def __init__(self, renders: _Renders, first: Path):
        self.renders, self.first = renders, first
        scene = renders.scene(first)
        self.frames = [] if isinstance(scene, str) else list(range(scene.frames))

    def run(self, asset: Path, findings: list[Finding]) -> None:
        if asset == self.first:
            return
        want = self.renders.get(self.first, self.frames, CHECK_SIZE)
        got = self.renders.get(asset, self.frames, CHECK_SIZE)
        if isinstance(want, str) or isinstance(got, str):
            findings.append(Finding(self.name, asset.name, "fail", want if isinstance(want, str) else got))
            return
        if got.shape != want.shape:
            findings.append(Finding(self.name, asset.name, "fail", f"has {len(got)} frames where "
                                    f"{self.first.name} has {len(want)}"))
            return
        scores = [psnr(a, b) for a, b in zip(got, want, strict=True)]
        worst = int(np.argmin(scores))
        findings.append(Finding(self.name, asset.name, "pass" if scores[worst] >= AGREE_PSNR else "fail",
                                f"renders against {self.first.name}, frame by frame ({len(scores)} frames at "
                                f"{CHECK_SIZE[0]}x{CHECK_SIZE[1]}): worst PSNR {_db(scores[worst])} at frame "
                                f"{self.frames[worst]} (at least {AGREE_PSNR:g} dB)"))


class MatchesReference:
    name = "reference"

    def __init__(self, renders: _Renders, ref_dir: Path, min_psnr: float):
        self.renders, self.ref_dir, self.min_psnr = renders, ref_dir, min_psnr
        self.manifest = jsonio.read(ref_dir / "manifest.json", "leafusd.reference")

    def run(self, asset: Path, findings: list[Finding]) -> None:
        m = self.manifest
        if asset.stem != m["name"] and asset.name != m["source"]:
            return
        size = (m["size"][0], m["size"][1])
        got = self.renders.get(asset, m["frames"], size)
        if isinstance(got, str):
            findings.append(Finding(self.name, asset.name, "fail", got))
            return
        scores = []
        for img, file in zip(got, m["files"], strict=True):
            want = image.read_rgb(self.ref_dir / file)
            scores.append(psnr(img, want) if want.shape == img.shape else -np.inf)
        worst = min(scores)
        findings.append(Finding(self.name, asset.name, "pass" if worst >= self.min_psnr else "fail",
                                f"against {self.ref_dir} at frames {m['frames']}: worst PSNR {_db(worst)} "
                                f"(at least {self.min_psnr:g} dB)"))


def _db(value: float) -> str:
    return "identical" if value == np.inf else f"{value:.1f} dB"


def validate(folder: str | os.PathLike, *, reference: str | os.PathLike | None = None,
             min_psnr: float = MIN_PSNR) -> list[Finding]:
    """Every check on every asset of an export folder."""
    folder = Path(folder)
    if not folder.is_dir():
        raise InputError(f"{folder}: not a folder")
    assets = sorted(p for p in folder.iterdir() if p.suffix.lower() in ASSET_SUFFIXES and not p.name.startswith("."))
    if not assets:
        raise InputError(f"{folder}: holds no .usda, .usdc, .usdz, .glb or .gltf asset")
    renders = _Renders()
    khronos = KhronosValidation()
    khronos.prepare(assets)
    first = next((a for a in assets if a.suffix == ".usdc"), assets[0])
    checks: list = [UsdValidation(), khronos, FormatsAgree(renders, first)]
    findings: list[Finding] = []
    first_scene = renders.scene(first)
    if isinstance(first_scene, str):
        findings.append(Finding("formats-agree", first.name, "fail", first_scene))
    if reference is not None:
        checks.append(MatchesReference(renders, Path(reference), min_psnr))
    for asset in assets:
        for check in checks:
            try:
                check.run(asset, findings)
            except Exception as e:  # noqa: BLE001 - one broken asset must not lose the report on the others
                detail = str(e) if isinstance(e, InputError) else f"{type(e).__name__}: {e}"
                findings.append(Finding(check.name, asset.name, "fail", detail))
    if reference is not None and not any(f.check == "reference" for f in findings):
        findings.append(Finding("reference", "-", "fail", f"no asset in {folder} is the reference's "
                                f"{checks[-1].manifest['source']}"))
    return findings


def report_text(findings: list[Finding]) -> str:
    lines = []
    for f in findings:
        lines.append(f"{f.status.upper():4}  {f.check:15} {f.asset}: {f.detail}")
        lines += [f"        {m}" for m in f.messages[:20]]
    failed = sum(f.status == "fail" for f in findings)
    skipped = sum(f.status == "skip" for f in findings)
    lines.append(f"{len(findings)} checks: {len(findings) - failed - skipped} passed, {failed} failed, "
                 f"{skipped} skipped")
    return "\n".join(lines)
