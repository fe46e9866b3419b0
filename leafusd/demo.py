"""``leafusd demo``: the whole pipeline on the embedded default, in one folder.

1. synthesize the footage (70 clips by default);
2. extract its features;
3. learn patterns from them;
4. build the sample autumn street (the CC0 maple sprites and the background plate of ``samples/``);
5. export it as .usda, .usdc, .usdz, .glb and .gltf;
6. render an MP4 and a GIF preview with the reference compositor;
7. run ``leafusd validate`` on the export.

Every stage is timed; the summary says where each file is.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from contextlib import AbstractContextManager, nullcontext
from pathlib import Path

from .errors import InputError, check_seed
from .parallel import check_jobs
from .resources import resource_dir
from .text import plural

SCENE = resource_dir("samples") / "scenes" / "autumn_street.toml"
PREVIEW_SIZE = (960, 540)
GIF_SECONDS = 4.0

#: a progress factory: label -> context manager yielding a ``progress(done, total)`` callback or None
ProgressFactory = Callable[[str], AbstractContextManager]


def demo(out_dir: str | Path = "demo-out", *, clips: int = 70, leaves: int | None = None,
         duration: float | None = None, networks: int = 50, seed: int = 1, jobs: int = 2,
         progress: ProgressFactory | None = None) -> dict:
    """Run the pipeline into ``out_dir``; return a summary (files, counts, validation, seconds per stage)."""
    from . import exchange, export, learn, render, synth, validate
    from .exchange import scenefile
    from .extract import extract
    from .files import jsonio

    for name, value, least in (("clips", clips, 1), ("networks", networks, 1)):
        if value < least:
            raise InputError(f"{name} must be at least {least}, got {value}", parameter=name)
    check_seed(seed)  # here: synth and learn refuse a negative one too, but only after the folder is made
    jobs = check_jobs(jobs)
    # the scene first: a bad override is refused before minutes of synthesis
    cfg = scenefile.load_scene(SCENE if SCENE.is_file() else None, leaves=leaves, duration=duration)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    bars = progress or (lambda label: nullcontext(None))
    stages: list[dict] = []

    def stage(name: str, detail: str, started: float, **files) -> None:
        stages.append({"stage": name, "detail": detail, "seconds": round(time.perf_counter() - started, 2),
                       **{k: str(v) for k, v in files.items()}})

    t = time.perf_counter()
    with bars("synth") as bar:
        truth = synth.synthesize(out / "footage", clips=clips, seed=seed, jobs=jobs, progress=bar, force=True)
    frames = sum(len(s["frames"]) for s in truth["sequences"])
    stage("synth", f"{plural(clips, 'clip')}, {plural(frames, 'frame')}", t, path=out / "footage")

    t = time.perf_counter()
    with bars("extract") as bar:
        features = extract([out / "footage"], jobs=jobs, progress=bar)
    if not features["sequences"]:
        raise InputError(f"{out / 'footage'}: the extractor found no falling object in the synthesized footage")
    jsonio.write(out / "features.json", features, "leafusd.features")
    stage("extract", plural(len(features["sequences"]), "sequence"), t, path=out / "features.json")

    t = time.perf_counter()
    with bars("learn") as bar:
        if bar:
            bar(0, 1)
        patterns = learn.learn(features, networks=networks, seed=seed, subset=min(3, len(features["sequences"])),
                               source=str(out / "features.json"), jobs=jobs)
        if bar:
            bar(1, 1)
    jsonio.write(out / "patterns.json", patterns, "leafusd.patterns")
    stage("learn", f"{len(patterns['patterns'])} patterns", t, path=out / "patterns.json")

    t = time.perf_counter()
    stage("scene", f"{cfg.name}: {cfg.leaves} leaves over {cfg.duration:g} s at {cfg.fps:g} fps", t,
          path=SCENE if SCENE.is_file() else "built-in defaults")

    t = time.perf_counter()
    with bars("export") as bar:
        summary = export.export(patterns, cfg, out / "export", formats=exchange.writable(), force=True,
                                progress=bar)
    stage("export", f"{summary['leaves']} leaves, {summary['frames']} frames ({summary['instancing']})", t,
          path=out / "export")

    t = time.perf_counter()
    glb = out / "export" / f"{summary['name']}.glb"
    with bars("render") as bar:
        render.render(glb, out / "preview.mp4", size=PREVIEW_SIZE, jobs=jobs, progress=bar)
        gif_frames = max(1, min(summary["frames"], round(GIF_SECONDS * summary["fps"])))
        render.render(glb, out / "preview.gif", frames=range(gif_frames), size=(480, 270))
    size = f"{PREVIEW_SIZE[0]}x{PREVIEW_SIZE[1]}"
    stage("render", f"{summary['frames']} frames at {size}; GIF of the first {gif_frames}", t,
          path=out / "preview.mp4", gif=out / "preview.gif")

    t = time.perf_counter()
    findings = validate.validate(out / "export")
    failed = [f for f in findings if f.status == "fail"]
    skipped = [f for f in findings if f.status == "skip"]
    stage("validate", f"{plural(len(findings), 'check')}: {len(findings) - len(failed) - len(skipped)} passed, "
          f"{len(failed)} failed, {len(skipped)} skipped", t)
    return {"folder": str(out), "files": summary["files"], "leaves": summary["leaves"], "frames": summary["frames"],
            "fps": summary["fps"], "valid": not failed, "stages": stages,
            "checks": [f.__dict__ for f in findings], "seconds": round(sum(s["seconds"] for s in stages), 1)}


def summary_text(summary: dict) -> str:
    lines = [f"leafusd demo: {'done' if summary['valid'] else 'done, but validation FAILED'} in "
             f"{summary['seconds']:g} s; everything is in {summary['folder']}/"]
    for s in summary["stages"]:
        where = s.get("path", "")
        if "gif" in s:
            where += f", {s['gif']}"
        lines.append(f"  {s['stage']:9} {s['seconds']:6.1f} s  {s['detail']}" + (f"  ->  {where}" if where else ""))
    lines.append("  files     " + "\n            ".join(summary["files"]))
    for c in summary["checks"]:
        if c["status"] != "pass":
            lines.append(f"  {c['status'].upper()} {c['check']} {c['asset']}: {c['detail']}")
    return "\n".join(lines)
