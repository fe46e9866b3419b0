"""How fast `leafusd preview` shows the whole sample .glb: its first frame drawn, from navigation, in Debian's
headless Chromium (WebGL on SwiftShader), driven as tests/test_preview.py drives it (tests/interop/preview_drive.mjs).

It loads the page --repeat times in one browser (the server says no-store: each load fetches and parses the file
again) and prints the median time to the first drawn frame against the target of 2 s, with the median of its
parts (fetch and parse, draw) and of goto-to-ready. Needs Node, tests/interop/node_modules (playwright-core) and
/usr/bin/chromium (`make engines`).

    python bench/preview_load.py [--repeat 7]
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import tempfile
import threading
from pathlib import Path

from leafusd import export, preview
from leafusd.exchange import scenefile
from leafusd.files import jsonio

ROOT = Path(__file__).resolve().parent.parent
DRIVER = ROOT / "tests" / "interop" / "preview_drive.mjs"
#: The issue's target: the sample .glb's first frame drawn within 2 s of navigation.
TARGET_MS = 2000


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=7)
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp())
    cfg = scenefile.load_scene(ROOT / "samples" / "scenes" / "autumn_street.toml")
    summary = export.export(jsonio.read(ROOT / "samples" / "patterns" / "maple.json", "leafusd.patterns"), cfg, tmp,
                            formats=["glb"])
    glb = tmp / "autumn_street.glb"
    server = preview.make_server(preview.target(glb), port=0)
    threading.Thread(target=server.serve_forever, kwargs={"poll_interval": 0.1}, daemon=True).start()
    page = preview.url(server)
    steps = [{"op": "goto", "url": f"{page}?frame=120&paused=1&size=960x540&load={k}", "name": f"load{k}"}
             for k in range(args.repeat)]
    (tmp / "steps.json").write_text(json.dumps(steps))
    try:
        r = subprocess.run(["node", str(DRIVER), str(tmp / "steps.json")], capture_output=True, text=True,
                           timeout=600)
    finally:
        server.shutdown()
        server.server_close()
    if r.returncode != 0 or not r.stdout:
        raise SystemExit(f"the driver failed: {r.stderr}")
    results = [json.loads(r.stdout)["results"][f"load{k}"] for k in range(args.repeat)]
    states = [res["state"] for res in results]
    first = statistics.median(s["firstDrawMs"] for s in states)
    print(f"preview: the sample .glb ({glb.stat().st_size / 1e6:.1f} MB, {summary['leaves']} leaves, "
          f"{summary['frames']} frames), median of {args.repeat} loads in headless Chromium")
    print(f"  first frame drawn  {first:.0f} ms after navigation (target {TARGET_MS}: {first / TARGET_MS:.2f}x it)")
    print(f"  fetch and parse    {statistics.median(s['loadMs'] for s in states):.0f} ms")
    print(f"  draw               {statistics.median(s['drawMs'] for s in states):.0f} ms")
    print(f"  goto to ready      {statistics.median(res['wallMs'] for res in results):.0f} ms")


if __name__ == "__main__":
    main()
