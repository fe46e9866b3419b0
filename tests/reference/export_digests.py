"""Digests of every export of the two sample scenes, in all five formats and both USD instancing forms.

A refactor of the exchange layer must leave these bytes alone. Run it before and after:

    python tests/reference/export_digests.py --write /tmp/before.json
    python tests/reference/export_digests.py --check /tmp/before.json

A .usdz is digested by its members' names and bytes (its members once carried their write time; now each has
the zip epoch, files.zipdate, and the member digests kept the committed figures valid).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
SCENES = ("autumn_street", "cherry_blossom")
INSTANCING = ("xform", "pointinstancer")


def digest(path: Path) -> str:
    if path.suffix == ".usdz":
        h = hashlib.sha256()
        with zipfile.ZipFile(path) as z:
            for info in z.infolist():
                h.update(info.filename.encode() + b"\0" + z.read(info) + b"\0")
        return h.hexdigest()
    return hashlib.sha256(path.read_bytes()).hexdigest()


def digests() -> dict[str, str]:
    from leafusd import export
    from leafusd.exchange import scenefile
    from leafusd.files import jsonio

    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in SCENES:
            cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / f"{name}.toml")
            patterns = jsonio.read(cfg.patterns_file, "leafusd.patterns")
            for instancing in INSTANCING:
                folder = Path(tmp) / f"{name}-{instancing}"
                export.export(patterns, cfg, folder, formats=["usda", "usdc", "usdz", "glb", "gltf"],
                              instancing=instancing)
                for f in sorted(p for p in folder.rglob("*") if p.is_file()):
                    out[f"{name}-{instancing}/{f.relative_to(folder)}"] = digest(f)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    group = ap.add_mutually_exclusive_group(required=True)
    group.add_argument("--write", type=Path, help="write the digests to this JSON file")
    group.add_argument("--check", type=Path, help="compare with digests written earlier")
    args = ap.parse_args()
    now = digests()
    if args.write:
        args.write.write_text(json.dumps(now, indent=1, sort_keys=True) + "\n")
        print(f"{len(now)} files digested into {args.write}")
        return 0
    before = json.loads(args.check.read_text())
    changed = sorted(k for k in before.keys() | now.keys() if before.get(k) != now.get(k))
    for k in changed:
        print(f"differs: {k}" if k in before and k in now else f"{'only before' if k in before else 'only now'}: {k}")
    print(f"{len(now)} files, {len(changed)} differ")
    return 1 if changed else 0


if __name__ == "__main__":
    sys.exit(main())
