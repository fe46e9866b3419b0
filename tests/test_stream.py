"""Renders and clips go to their encoder as they are drawn, in bounded memory; a killed run takes its encoder and
workers with it and leaves nothing that a rerun keeps; a job over the memory limit is refused up front with the
figure and the option; ffmpeg's own lines are kept for --debug (issue 16)."""

from __future__ import annotations

import hashlib
import os
import re
import resource
import signal
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from leafusd import memory, parallel, render, synth
from leafusd.cli.options import default_jobs
from leafusd.errors import InputError
from leafusd.files import atomic, gif, publish, video

from .conftest import run_cli

ROOT = Path(__file__).resolve().parents[1]
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"
SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
#: A render long enough to be killed while it encodes: 1800 frames (60 s at 30 fps) at 640x360.
LONG = ["--size", "640x360", "--quiet"]


def cli(*args: str) -> list[str]:
    return [sys.executable, "-m", "leafusd.cli", *args]


@pytest.fixture(scope="module")
def street(tmp_path_factory) -> Path:
    """The sample street (80 leaves over 3 s, 90 frames), as a .glb."""
    sys.path.insert(0, str(ROOT / "tests" / "reference"))
    import regenerate

    folder = tmp_path_factory.mktemp("street")
    regenerate.export_sample("autumn_street", folder)
    return folder / "autumn_street.glb"


@pytest.fixture(scope="module")
def long_street(tmp_path_factory) -> Path:
    """40 leaves over 60 s (1800 frames) as a .glb."""
    folder = tmp_path_factory.mktemp("long")
    r = run_cli("export", str(PATTERNS), "-o", str(folder), "--scene", str(SCENE), "--leaves", "40", "--duration",
                "60", "--format", "glb", "--quiet")
    assert r.returncode == 0, r.stderr
    return folder / "autumn_street.glb"


@pytest.fixture(scope="module")
def hour(tmp_path_factory) -> Path:
    """3 leaves over an hour at 30 fps: 108,000 frames."""
    folder = tmp_path_factory.mktemp("hour")
    r = run_cli("export", str(PATTERNS), "-o", str(folder), "--leaves", "3", "--duration", "3600", "--format", "glb",
                "--quiet")
    assert r.returncode == 0, r.stderr
    return folder / "leaffall.glb"


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


# ---------------------------------------------------------------------------------------------- streaming
@pytest.mark.parametrize("suffix", [".mp4", ".gif"])
@pytest.mark.slow
def test_streamed_outputs_are_the_bytes_of_the_frames_in_memory_with_any_jobs(street, tmp_path, suffix,
                                                                              monkeypatch):
    """Streaming changes nothing in the file: frame by frame (one process, or blocks from two workers through the
    ring) gives the bytes that encoding the whole array gives, so the frames arrive complete and in order."""
    monkeypatch.setattr(parallel, "cpus", lambda: 2)
    scene = render.read_scene(street)
    frames = range(5, 62)  # 57 frames: blocks of 15 on two workers, the last one short
    whole = render.render_frames(scene, frames, (320, 180))
    render.write_frames(tmp_path / f"array{suffix}", whole, scene.fps)
    for jobs in (1, 2):
        render.write_frames(tmp_path / f"j{jobs}{suffix}", render.iter_frames(scene, frames, (320, 180), jobs=jobs),
                            scene.fps)
        assert sha(tmp_path / f"j{jobs}{suffix}") == sha(tmp_path / f"array{suffix}")


@pytest.mark.slow
def test_iter_frames_gives_each_frame_to_keep(street, monkeypatch):
    """The frames from the ring are copies: keeping them all (as a slow consumer might) gives every frame, not the
    last contents of a reused slot."""
    monkeypatch.setattr(parallel, "cpus", lambda: 2)
    scene = render.read_scene(street)
    kept = list(render.iter_frames(scene, range(0, 40), (160, 90), jobs=2))
    assert np.array_equal(np.stack(kept), render.render_frames(scene, range(0, 40), (160, 90)))


def peak_rss(command: list[str]) -> int:
    """The largest peak RSS (bytes) of a command's processes (leafusd, its workers, ffmpeg) as it runs to its end."""
    run = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    _, status, usage = os.wait4(run.pid, 0)
    assert os.waitstatus_to_exitcode(status) == 0, run.stderr.read()
    return usage.ru_maxrss * 1024


@pytest.mark.parametrize(("jobs", "output"), [(1, "x.mp4"), (2, "x.mp4"), (2, "frames")])
@pytest.mark.slow
def test_memory_does_not_grow_with_the_frame_count(long_street, tmp_path, jobs, output):
    """60 frames and 600 frames of 640x360 (the 540 more would be 373 MB in memory) peak within 40 MB of each
    other: the frames go to the encoder, or to their PNG files, as they are drawn."""
    peaks = [peak_rss(cli("render", str(long_street), "-o", str(tmp_path / f"{n}{output}"), "--frames", f"0:{n}",
                          "--jobs", str(jobs), *LONG)) for n in (60, 600)]
    assert peaks[1] - peaks[0] < 40 * 2**20, [p / 2**20 for p in peaks]


# ---------------------------------------------------------------------------------------------- killed runs
def processes() -> dict[int, tuple[int, str, str, str]]:
    """Every process: pid -> (parent pid, state, start time, command name), from /proc."""
    table = {}
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                head, tail = (d / "stat").read_text().rsplit(")", 1)
            except OSError:
                continue
            fields = tail.split()
            table[int(d.name)] = (int(fields[1]), fields[0], fields[19], head.split("(", 1)[1])
    return table


def descendants(pid: int) -> dict[int, tuple[str, str]]:
    """The live processes under ``pid``: pid -> (start time, command name)."""
    table, found, frontier = processes(), {}, [pid]
    while frontier:
        parent = frontier.pop()
        for child, (ppid, _, start, name) in table.items():
            if ppid == parent and child not in found:
                found[child] = (start, name)
                frontier.append(child)
    return found


def alive(pid: int, start: str) -> bool:
    """``pid`` is the process that started at ``start`` and it has not ended (a zombie has)."""
    entry = processes().get(pid)
    return entry is not None and entry[2] == start and entry[1] not in ("Z", "X")


def kill_while_encoding(command: list[str], after: float | None, *, encoders: int = 1,
                        writing: Path | Callable[[], Path] | None = None) -> dict[int, tuple[str, str]]:
    """Start ``command``, wait until ``encoders`` ffmpeg processes of it have run (None: do not wait) and ``after``
    more seconds, then until a hidden file is in ``writing`` while an ffmpeg of it runs, if given, and kill -9 it.
    Returns every process it had started, its workers and encoders."""
    run = subprocess.Popen(command, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    seen: dict[int, tuple[str, str]] = {}
    deadline = time.monotonic() + 60
    while after is not None and sum(n.startswith("ffmpeg") for _, n in seen.values()) < encoders:
        assert run.poll() is None and time.monotonic() < deadline, run.stderr.read()
        seen |= descendants(run.pid)
        time.sleep(0.02)
    end = time.monotonic() + (after or 0.3)
    while time.monotonic() < end:
        seen |= descendants(run.pid)
        time.sleep(0.02)
    while writing is not None and not (hidden_sizes(writing() if callable(writing) else writing) and any(
            n.startswith("ffmpeg") for _, n in descendants(run.pid).values())):
        assert run.poll() is None and time.monotonic() < deadline + 60, run.stderr.read()
        time.sleep(0.01)
    assert run.poll() is None, "the run ended before it could be killed"
    seen |= descendants(run.pid)
    run.send_signal(signal.SIGKILL)
    run.wait()
    return seen


def assert_all_ended(seen: dict[int, tuple[str, str]]) -> None:
    deadline = time.monotonic() + 10
    while [p for p, (start, _) in seen.items() if alive(p, start)] and time.monotonic() < deadline:
        time.sleep(0.05)
    assert [(p, name) for p, (start, name) in seen.items() if alive(p, start)] == []


def hidden_sizes(folder: Path) -> dict[str, int]:
    return {p.name: p.stat().st_size for p in folder.glob(".*")} if folder.exists() else {}


@pytest.mark.parametrize(("jobs", "after"), [(2, None), (1, 0.0), (2, 0.5), (2, 2.0)])
@pytest.mark.slow
def test_a_killed_render_takes_its_encoder_along_and_a_rerun_cleans_up(long_street, tmp_path, jobs, after):
    out = tmp_path / "out"
    seen = kill_while_encoding(cli("render", str(long_street), "-o", str(out / "x.mp4"), "--jobs", str(jobs), *LONG),
                               after)
    if after is not None:  # killed while it encoded: ffmpeg (and the workers) were running
        names = [name for _, name in seen.values()]
        assert any(n.startswith("ffmpeg") for n in names), names
        assert sum(not n.startswith("ffmpeg") for n in names) >= (2 if jobs == 2 else 0), names  # the workers
    assert_all_ended(seen)
    # no finished output, and nothing left growing
    assert not [p for p in out.iterdir() if not p.name.startswith(".")] if out.exists() else True
    before = hidden_sizes(out)
    time.sleep(1.0)
    assert hidden_sizes(out) == before
    if after is not None:  # the temporary file is there, unfinished: ffmpeg was killed, it did not end the file
        temps = [n for n in before if re.fullmatch(r"\.x\.[a-z0-9_]{8}\.mp4", n)]
        assert len(temps) == 1 and sorted(before) == [temps[0], f"{temps[0]}.lock"], before  # and its lock file
        assert b"moov" not in (out / temps[0]).read_bytes()  # an MP4's index, written last
    r = run_cli("render", str(long_street), "-o", str(out / "x.mp4"), "--frames", "0:20", *LONG)
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["x.mp4"]  # exactly the output, no hidden file


@pytest.mark.parametrize("after", [0.0, 1.5])
@pytest.mark.slow
def test_a_killed_synth_takes_its_workers_and_encoders_along_and_a_rerun_cleans_up(tmp_path, after, monkeypatch):
    out = tmp_path / "footage"

    def staging() -> Path:  # synth writes into a hidden sibling, swapped in whole at the end (files.publish)
        found = sorted(tmp_path.glob(f".footage{publish.SWAP_MARK}*"))
        return found[0] if found else tmp_path / "none yet"

    seen = kill_while_encoding(cli("synth", "-o", str(out), "--clips", "40", "--jobs", "2", "--quiet"), after,
                               encoders=2, writing=staging)  # between two clips a worker designs the next, unwritten
    assert sum(name.startswith("ffmpeg") for _, name in seen.values()) >= 2
    assert_all_ended(seen)
    assert sorted(p.name for p in out.iterdir()) == [], list(out.iterdir())  # nothing of the killed run shows
    before = hidden_sizes(staging())
    assert before and all(re.fullmatch(r"\.clip_\d{3}\.[a-z0-9_]{8}\.mp4(\.lock)?", n) for n in before), before
    time.sleep(1.0)
    assert hidden_sizes(staging()) == before  # no orphaned encoder finishes a clip
    assert not [n for n in before if b"moov" in (staging() / n).read_bytes()]
    r = run_cli("synth", "-o", str(out), "--clips", "2", "--force", "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in out.iterdir()) == ["capture.json", "clip_000.mp4", "clip_001.mp4", "truth.json"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["footage"]  # the killed run's staging folder removed


def test_remove_stale_removes_only_what_nobody_holds(tmp_path):
    target = tmp_path / "x.mp4"
    left = tmp_path / ".x.abcd_123.mp4"  # a killed run's temporary file: nobody holds it
    left.write_bytes(b"half a video")
    keep = [tmp_path / ".x.abcd_123.gif", tmp_path / ".y.abcd_123.mp4", tmp_path / ".x.ABCDEFGH.mp4",
            tmp_path / ".x.abc.mp4", tmp_path / "x.abcd_123.mp4"]  # another suffix, file, name, or not hidden
    for p in keep:
        p.write_bytes(b"mine")
    (tmp_path / ".x.zzzz_999.mp4").symlink_to(tmp_path / "x.abcd_123.mp4")
    with atomic.atomic_path(target, hold=True) as tmp:
        tmp.write_bytes(b"being written")
        assert atomic.remove_stale([target]) == [left]  # the file being written is held: it stays
        assert tmp.exists() and not left.exists()
    assert target.read_bytes() == b"being written"
    assert all(p.exists() for p in keep) and (tmp_path / ".x.zzzz_999.mp4").is_symlink()


# ---------------------------------------------------------------------------------------------- memory
def refused(r: subprocess.CompletedProcess, option: str) -> str:
    assert r.returncode == 2, r.stderr
    line = r.stderr.strip()
    assert "\n" not in line and "Traceback" not in line, line
    assert re.search(r"would take about \d+\.\d GB .*more than the 2 GB leafusd allows; .*" + re.escape(option), line)
    return line


@pytest.mark.parametrize(("output", "extra", "option"), [
    ("x.mp4", ["--size", "16384x9216"], "use a smaller --size (at most about "),  # the issue's
    ("x.mp4", ["--size", "8192x4608"], "use a smaller --size (at most about "),
    ("frames", ["--size", "16384x9216", "--jobs", "2"], "use a smaller --size (at most about "),
    ("x.gif", ["--size", "16384x9216"], "use a smaller --size"),
])
def test_a_render_over_the_limit_is_refused_before_it_starts(street, tmp_path, output, extra, option):
    t = time.monotonic()
    line = refused(run_cli("render", str(street), "-o", str(tmp_path / "out" / output), *extra), option)
    assert str(tmp_path / "out" / output) in line and time.monotonic() - t < 15
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
def test_a_gif_of_too_many_frames_is_refused_with_the_frames_that_fit(hour, tmp_path):
    line = refused(run_cli("render", str(hour), "-o", str(tmp_path / "long.gif")), "render fewer --frames (at most ")
    assert "108000 frames at 1280x720" in line and "scaled-down frames" in line
    line = refused(run_cli("render", str(hour), "-o", str(tmp_path / "long.gif"), "--frames", "0:100000",
                           "--size", "320x180"), "render fewer --frames (at most ")
    most = int(re.search(r"at most (\d+) at 320x180", line).group(1))
    scene, jobs = render.read_scene(hour), default_jobs()  # what the command ran with
    assert memory.fits(render.render_memory(scene, most, (320, 180), kind=".gif", jobs=jobs))
    assert not memory.fits(render.render_memory(scene, most + 1, (320, 180), kind=".gif", jobs=jobs))
    assert not (tmp_path / "long.gif").exists()


@pytest.mark.slow
def test_a_gif_of_a_long_still_run_is_written(hour, tmp_path):
    """Pillow gives a run of unchanged frames one picture whose delay is their sum; an hour's blank sky would pass
    the 16 bits a delay has (655 s), so the run is broken, and every frame keeps its time."""
    render.render(hour, tmp_path / "still.gif", frames=slice(0, 40000), size=(160, 90))
    from PIL import Image

    with Image.open(tmp_path / "still.gif") as g:
        delays = []
        for k in range(g.n_frames):
            g.seek(k)
            delays.append(g.info["duration"])
    assert max(delays) <= gif.MAX_DELAY_MS and len(delays) > 2
    # the pictures' delays are whole centiseconds (a GIF's) and add up to the 40,000 frames at 30 fps
    assert sum(delays) == round(40000 / 30 * 1000, -1)


@pytest.mark.parametrize(("kind", "size", "jobs", "option"), [
    (".mp4", (3840, 2160), 8, "jobs"), (".mp4", (1920, 1080), 40, "jobs"), ("folder", (7680, 4320), 8, "jobs"),
    (".mp4", (3840, 2160), 1, None), (".mp4", (960, 540), 2, None),
    ("folder", (16384, 9216), 8, "size"), (".mp4", (7680, 4320), 1, "size"),
    ("array", (1280, 720), 1, "frames"), (".gif", (640, 360), 1, None),
])
def test_the_advice_names_the_option_and_the_most_that_fits(street, monkeypatch, kind, size, jobs, option):
    monkeypatch.setattr(parallel, "cpus", lambda: 64)
    scene = render.read_scene(street)
    count = 1200 if kind == "array" else 90
    if option is None:  # under the limit: the figure, no refusal
        assert render.refuse_oversized_render(scene, count, size, kind=kind, jobs=jobs, what="x") < memory.MEMORY_LIMIT
        return
    with pytest.raises(InputError, match=r"^x would take about [\d.]+ GB") as e:
        render.refuse_oversized_render(scene, count, size, kind=kind, jobs=jobs, what="x")
    assert e.value.parameter == option
    most = re.search(r"at most (?:about )?(\d+)(?:x(\d+))?", str(e.value))
    if option == "jobs":
        j = int(most.group(1))
        assert memory.fits(render.render_memory(scene, count, size, kind=kind, jobs=j))
        assert not memory.fits(render.render_memory(scene, count, size, kind=kind, jobs=j + 1))
    elif option == "frames":
        c = int(most.group(1))
        assert memory.fits(render.render_memory(scene, c, size, kind=kind))
        assert not memory.fits(render.render_memory(scene, c + 1, size, kind=kind))
    else:
        w, h = int(most.group(1)), int(most.group(2))
        assert abs(w / h - size[0] / size[1]) < 0.01
        assert memory.fits(render.render_memory(scene, count, (w, h), kind=kind, jobs=jobs))
        bigger = (round((h + 2) * size[0] / size[1] / 2) * 2, h + 2)  # the next even size at this aspect
        assert not memory.fits(render.render_memory(scene, count, bigger, kind=kind, jobs=jobs))


def test_render_frames_refuses_an_array_over_the_limit(long_street):
    scene = render.read_scene(long_street)
    with pytest.raises(InputError, match=r"^1000 frames of 1280x720 in memory would take about 2\.6 GB \(the 1000 "
                                         r"frames 2\.6 GB\), .*render fewer frames=A:B \(at most 7\d\d at 1280x720\)$"):
        render.render_frames(scene, range(1000), (1280, 720))
    # when a single frame is too much, fewer frames cannot help
    with pytest.raises(InputError, match=r"^90 frames of 16384x9216 in memory would take about 40\.5 GB .*; use a "
                                         r"smaller size=WxH \(at most about \d+x\d+ at this aspect\)$"):
        render.render_frames(scene, range(90), (16384, 9216))


@pytest.mark.parametrize(("extra", "option"), [
    (["--size", "4096x4096"], "use a smaller --size (at most about "),
    (["--size", "4096x4096", "--codec", "ffv1"], "use a smaller --size (at most about "),
    (["--size", "4096x2160"], "use a smaller --size (at most about "),
])
def test_a_synth_over_the_limit_is_refused_before_it_starts(tmp_path, extra, option):
    t = time.monotonic()
    refused(run_cli("synth", "-o", str(tmp_path / "f"), "--clips", "2", *extra), option)
    assert not (tmp_path / "f").exists() and time.monotonic() - t < 10


@pytest.mark.parametrize(("size", "jobs"), [((2048, 2048), 8), ((1920, 1080), 16)])
def test_a_synth_of_many_jobs_is_told_how_many_fit(tmp_path, monkeypatch, size, jobs):
    monkeypatch.setattr(parallel, "cpus", lambda: 64)
    message = (rf"^{re.escape(str(tmp_path / 'f'))}: clips of {size[0]}x{size[1]}, {jobs} at a time, would take about "
               r"[\d.]+ GB .*use fewer jobs=N \(at most (\d+)\)$")
    with pytest.raises(InputError, match=message) as e:
        synth.synthesize(tmp_path / "f", clips=40, size=size, jobs=jobs)
    j = int(re.search(r"at most (\d+)", str(e.value)).group(1))
    assert e.value.parameter == "jobs" and not (tmp_path / "f").exists()
    assert memory.fits(synth.synth_memory(size, jobs=j)) and not memory.fits(synth.synth_memory(size, jobs=j + 1))


def measured(code: str, cwd: Path) -> int:
    """Peak RSS that ``code`` takes in a fresh process (bytes): the number it prints last."""
    r = subprocess.run([sys.executable, "-c", PEAK + code], capture_output=True, text=True, cwd=cwd,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0, r.stderr
    return int(r.stdout.split()[-1])


PEAK = """
import re, resource
import numpy as np
import cv2, scipy.integrate, scipy.ndimage, scipy.optimize, scipy.spatial  # libraries, loaded on first use
def rss(key):
    return rss_of("self", key)
def rss_of(pid, key):
    return int(re.search(key + r":\\s+(\\d+)", open(f"/proc/{pid}/status").read()).group(1)) * 1024
def reset():
    open("/proc/self/clear_refs", "w").write("5")  # the peak starts again from here
"""


@pytest.mark.slow
def test_the_estimates_hold_for_a_real_run(street, tmp_path):
    """The constants behind the estimates are upper bounds of what a run takes, and not far above it: x264 on
    frames of noise (its most), drawing the sample street, drawing a clip with every condition."""
    # ffmpeg's own memory, watched while it runs: what it allocates (RssAnon), not its 170 MB binary's pages that
    # are mapped (RssFile: page cache, which a freshly unpacked binary fills in larger pieces) nor, as its rusage
    # would, the pages it shared with this process between fork and exec
    encoder = measured("import threading, time\nfrom leafusd.files import video\n"
                       "frame = np.random.default_rng(0).integers(0, 255, (360, 640, 3), np.uint8)\n"
                       "peak = [0]\n"
                       "def watch(pid):\n"
                       "    while True:\n"
                       "        try:\n"
                       "            peak[0] = max(peak[0], rss_of(pid, 'RssAnon'))\n"
                       "        except (OSError, AttributeError):\n"
                       "            return\n"
                       "        time.sleep(0.002)\n"
                       "with video.VideoWriter('x.mp4', (640, 360), 30, crf=18) as out:\n"
                       "    watcher = threading.Thread(target=watch, args=(out._encoder.process.pid,), daemon=True)\n"
                       "    watcher.start()\n"
                       "    for i in range(60):\n"
                       "        out.write(np.roll(frame, 3 * i, axis=1))\n"
                       "watcher.join()\n"
                       "print(peak[0])", tmp_path)
    want = video.encoder_memory((640, 360), "h264")
    assert 0.6 * want < encoder <= want, (encoder, want)
    drawing = measured("from leafusd import render\n"
                       f"scene = render.read_scene({str(street)!r})\n"
                       "reset(); base = rss('VmRSS')\n"
                       "for _ in render.iter_frames(scene, range(0, 90, 3), (1920, 1080)): pass\n"
                       "print(rss('VmHWM') - base)", tmp_path)
    need = memory.total(render.render_memory(render.read_scene(street), 30, (1920, 1080), kind=".gif")[:3])
    assert 0.3 * need < drawing <= need, (drawing, need)  # the matrices, the backdrop and drawing, on one process
    clip = measured("from leafusd import synth\nc = synth.make_conditions('real', intruder=True)\n"
                    "cam = synth.Camera(synth.FOCAL_PX_480 * 960 / 480, 960, 840, 0.0)\n"
                    "reset(); base = rss('VmRSS')\n"
                    "for _ in synth.clip_drawing(0, 3, 'leaf', cam, 125.0, c, '.mp4')[0]: pass\n"
                    "print(rss('VmHWM') - base)", tmp_path)
    want = synth.DRAW_BASE_BYTES + synth.DRAW_BYTES_PER_PIXEL * 960 * 840
    assert 0.5 * want < clip <= want, (clip, want)


# ---------------------------------------------------------------------------------------------- ffmpeg's lines
def file_size_limit() -> None:
    resource.setrlimit(resource.RLIMIT_FSIZE, (64 * 1024, 64 * 1024))


@pytest.mark.slow
def test_ffmpegs_own_lines_are_kept_for_debug_and_its_failure_names_the_file(street, tmp_path):
    """A file-size limit stops ffmpeg with its own error: leafusd says it in one line naming the output, with the
    last thing ffmpeg said and none of its log; --debug shows the log."""
    out = tmp_path / "x.mp4"
    r = subprocess.run(cli("render", str(street), "-o", str(out), "--size", "640x360"), capture_output=True, text=True,
                       preexec_fn=file_size_limit)
    assert r.returncode == 2
    *progress, last = r.stderr.splitlines(keepends=True)  # progress lines (on a pipe too) before the error
    assert all(re.fullmatch(r"leafusd render: \d+/\d+\n", line) for line in progress), r.stderr
    assert re.fullmatch(rf"leafusd render: error: {re.escape(str(out))}: the encoder \(ffmpeg\) failed while writing "
                        r"it: [^\[\n]*File too large\n", last), r.stderr
    assert list(tmp_path.iterdir()) == []  # no output, no temporary file
    r = subprocess.run(cli("--debug", "render", str(street), "-o", str(out), "--size", "640x360"), capture_output=True,
                       text=True, preexec_fn=file_size_limit)
    assert r.returncode == 2 and re.search(r"^leafusd\.ffmpeg: .*x\.mp4: \[out#0/mp4 @ 0x[0-9a-f]+\] .*File too large",
                                           r.stderr, re.M), r.stderr
    assert list(tmp_path.iterdir()) == []


def command_line(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return b""


@pytest.mark.slow
def test_an_encoder_killed_from_outside_is_named_and_leaves_nothing(long_street, tmp_path):
    out = tmp_path / "x.mp4"
    run = subprocess.Popen(cli("render", str(long_street), "-o", str(out), *LONG), stdout=subprocess.PIPE,
                           stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 60
    while not (encoders := [p for p, (_, n) in descendants(run.pid).items() if n.startswith("ffmpeg")
                            and b"rawvideo" in command_line(p)]):  # the encoder, not imageio-ffmpeg's -version probe
        assert run.poll() is None and time.monotonic() < deadline, run.stderr.read()
        time.sleep(0.02)
    os.kill(encoders[0], signal.SIGKILL)  # as the OOM killer would
    assert run.wait(timeout=60) == 2
    assert run.stderr.read() == f"leafusd render: error: {out}: the encoder (ffmpeg) was killed (SIGKILL) while " \
                                "writing it\n"
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
def test_opencvs_ffmpeg_is_quiet_about_a_broken_clip_unless_debug(footage, tmp_path, monkeypatch):
    monkeypatch.delenv("OPENCV_FFMPEG_LOGLEVEL", raising=False)
    clip = footage / "clip_000.mp4"
    (tmp_path / "cut.mp4").write_bytes(clip.read_bytes()[: clip.stat().st_size // 2])  # no index ("moov atom")
    # a process: OpenCV reads its FFmpeg's log level when it is loaded
    r = run_cli("extract", str(tmp_path / "cut.mp4"), "-o", str(tmp_path / "f.json"), process=True)
    assert r.returncode == 2 and "cut.mp4: not a readable video" in r.stderr
    assert "moov atom" not in r.stderr and "@ 0x" not in r.stderr, r.stderr
    r = run_cli("--debug", "extract", str(tmp_path / "cut.mp4"), "-o", str(tmp_path / "f.json"), process=True)
    assert "moov atom not found" in r.stderr, r.stderr


@pytest.mark.parametrize("fps, step", [(30, 2), (24, 2), (29.97, 2), (100, 2), (125, 3), (240, 5)])
def test_a_gif_plays_at_the_frames_rate(tmp_path, fps, step):
    """A GIF's delays are whole centiseconds: each picture's is where its frames end, rounded, less where the
    picture before ended, so the clip lasts what its frames do (one delay for all of them made a 30 fps clip play
    11% fast); above 100 fps fewer frames are kept, as browsers show delays under 2 cs at 10."""
    from PIL import Image

    count = 61
    ramp = np.repeat(np.linspace(0, 255, 64).astype(np.uint8)[None, :, None], 40, axis=0).repeat(3, axis=2)
    frames = (np.roll(ramp, k, axis=1) for k in range(count))  # each frame differs, in the first one's colours
    gif.write_gif(tmp_path / "a.gif", frames, fps)
    with Image.open(tmp_path / "a.gif") as g:
        delays = []
        for k in range(g.n_frames):
            g.seek(k)
            delays.append(g.info["duration"])
    kept = -(-count // step)
    assert len(delays) == kept == gif.kept_frames(count, fps)
    assert sum(delays) == 10 * round(100 * step * kept / fps)  # the kept frames' time, to a centisecond
    assert min(delays) >= 10 * gif.MIN_DELAY_CS and max(delays) - min(delays) <= 10


@pytest.mark.parametrize("fps", [0.005, 0.003])
def test_a_gif_whose_frames_stay_too_long_is_refused(tmp_path, fps):
    """A still run is split so that no picture passes a delay's 16 bits; a frame that stays more than half of it
    could not be split (two identical full frames are merged again): refused, naming the file, nothing written."""
    still = np.zeros((4, 32, 48, 3), np.uint8)
    with pytest.raises(InputError, match=r"a\.gif: a preview GIF shows a frame for at most 327\.675 s"):
        gif.write_gif(tmp_path / "a.gif", still, fps)
    assert list(tmp_path.iterdir()) == []


def test_a_gif_of_frames_that_stay_long_splits_its_still_runs(tmp_path):
    from PIL import Image

    gif.write_gif(tmp_path / "a.gif", np.zeros((9, 32, 48, 3), np.uint8), 0.0062)  # 322.6 s a kept frame
    with Image.open(tmp_path / "a.gif") as g:
        delays = []
        for k in range(g.n_frames):
            g.seek(k)
            delays.append(g.info["duration"])
    assert max(delays) <= gif.MAX_DELAY_MS and sum(delays) == 10 * round(100 * 2 * 5 / 0.0062)
