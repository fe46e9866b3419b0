"""One convention for every command (issue 25), held by walking the parser, and the messages it fixed: one --json
document, a closed pipe, one overwrite rule, one --jobs and --seed default, one meaning per option name, progress
on a pipe, plurals and sizes in the summaries."""

import argparse
import json
import os
import subprocess
import sys

from PIL import Image

from leafusd import cli, jit, som
from leafusd.cli import options, terminal
from leafusd.errors import InputError

from .conftest import ROOT, run_cli

SCENE = ROOT / "samples" / "scenes" / "autumn_street.toml"
PATTERNS = ROOT / "samples" / "patterns" / "maple.json"
KEYS = ["command", "inputs", "outputs", "summary", "warnings"]

#: What each option name shared by two or more commands means: one meaning a name, in every command that takes
#: it. A new shared name must be added here (the test below fails until it is), which is where a clash shows.
MEANINGS = {
    "-h": "help", "--debug": "tracebacks", "--quiet": "no progress, no summary",
    "-o": "the output: a file or a folder", "--json": "the summary as the one JSON document",
    "--force": "replace an output folder's earlier content", "--jobs": "processes or threads to use",
    "--seed": "the random seed", "--clips": "clips of footage to synthesize", "--leaves": "the scene's leaf count",
    "--duration": "the shot length, s", "--fps": "the output frame rate", "--size": "an output picture's WxH",
    "--exposure": "the shutter time as a share of the frame interval", "--networks": "SOMs to train",
    "--allow-outside": "let a file name files outside its folder", "--scene": "a scene TOML",
    "--frames": "a run of frames", "--patterns": "a patterns file",
}


def commands() -> dict[str, cli.Parser]:
    return cli.build_parser().commands


def visible(parser: cli.Parser) -> list[argparse.Action]:
    """A command's options as its --help shows them (deprecated spellings are hidden)."""
    return [a for a in parser.actions if a.option_strings and a.help is not argparse.SUPPRESS]


def flags(parser: cli.Parser) -> set[str]:
    return {o for a in visible(parser) for o in a.option_strings if o != "--output" and o != "--help"}


# ---------------------------------------------------------------------------------------- the parser, walked
def test_every_writer_takes_o_and_force_and_every_summary_json():
    writers = {name for name, p in commands().items() if "-o" in flags(p)}
    assert writers == {"synth", "extract", "learn", "export", "render", "demo", "plot"}
    for name in writers:
        assert "--force" in flags(commands()[name]), name
    for name, p in commands().items():
        if name != "preview":  # it serves until stopped: no summary
            assert "--json" in flags(p), name


def test_jobs_and_seed_have_one_default():
    jobs = {name: a.default for name, p in commands().items() for a in p.actions if a.dest == "jobs"}
    assert set(jobs) == {"synth", "extract", "learn", "render", "demo"}
    assert set(jobs.values()) == {options.default_jobs()}
    usable = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()
    assert options.default_jobs() == min(usable, options.MAX_DEFAULT_JOBS)
    seeds = {name: a for name, p in commands().items() for a in p.actions if a.dest == "seed"}
    assert set(seeds) == {"synth", "learn", "export", "demo"}
    for name, action in seeds.items():
        if name == "export":  # an override: the scene's own seed unless given
            assert action.default is None and "the scene's" in action.help
        else:
            assert action.default == options.DEFAULT_SEED == 0, name


def test_no_option_name_has_two_meanings():
    takers: dict[str, list[tuple[str, argparse.Action]]] = {}
    for name, p in commands().items():
        for a in visible(p):
            for o in a.option_strings:
                takers.setdefault(o, []).append((name, a))
    shared = {o for o, t in takers.items() if len(t) > 1 and o not in ("--output", "--help")}
    assert shared <= set(MEANINGS), f"shared option names without a meaning in the table: {shared - set(MEANINGS)}"
    for o in shared:
        kinds = {(a.dest, a.type, type(a).__name__) for _, a in takers[o]}
        assert len(kinds) == 1, (o, kinds)  # the same dest, type and action wherever the name is used
    # the names issue 25 found with two meanings: only one meaning is left visible
    assert not {"--fps", "--background", "--samples"} & flags(commands()["extract"])
    assert {"--input-fps", "--background-model", "--background-frames"} <= flags(commands()["extract"])


def test_inputs_are_positional_and_a_scene_is_taken_the_same_way():
    for name, p in commands().items():
        if name not in ("synth", "demo"):  # they read nothing
            assert any(not a.option_strings for a in p.actions), name
    for name in ("export", "plot"):
        assert "--scene" in flags(commands()[name])
        args = commands()[name].parse_args([str(SCENE), "-o", "x"])
        options.scene_or_input(args)
        assert (args.scene, args.input) == (str(SCENE), None)


def test_a_deprecated_spelling_still_works_and_warns(capsys):
    args = cli.build_parser().parse_args(["extract", "a.mp4", "-o", "f.json", "--samples", "9", "--fps", "60",
                                          "--background", "mog2"])
    assert (args.samples, args.fps, args.background) == (9, 60.0, "mog2")
    err = capsys.readouterr().err
    for old, new in (("--samples", "--background-frames"), ("--fps", "--input-fps"),
                     ("--background", "--background-model")):
        assert f"{old} is deprecated and goes in the next release; it is {new} now" in err
    assert len(args.warnings) == 3
    new = cli.build_parser().parse_args(["extract", "a.mp4", "-o", "f.json", "--background-frames", "9"])
    assert new.samples == 9 and not hasattr(new, "warnings") and capsys.readouterr().err == ""
    # an error about the value names the option as it was typed
    error = InputError("fps must be above 0", parameter="fps")
    assert cli.as_option(error, commands()["extract"]) == "--input-fps must be above 0"
    assert cli.as_option(error, commands()["extract"], args.spelled) == "--fps must be above 0"


# ------------------------------------------------------------------------------------------ --json and pipes
def json_of(r: subprocess.CompletedProcess, command: str) -> dict:
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert list(doc) == KEYS and doc["command"] == command
    assert r.stdout == json.dumps(doc, indent=terminal.JSON_INDENT) + "\n"  # one indent for every command
    return doc


def test_every_command_prints_one_json_document(footage, extracted, small_export, tmp_path):
    doc = json_of(run_cli("compare", str(extracted), str(footage / "truth.json"), "--json"), "compare")
    assert doc["inputs"] == [str(extracted), str(footage / "truth.json")] and doc["outputs"] == []
    assert doc["summary"]["tracked"]["fraction"] == 1.0
    out = tmp_path / "p.json"
    doc = json_of(run_cli("learn", str(extracted), "-o", str(out), "--networks", "2", "--steps", "200", "--json"),
                  "learn")
    assert doc["outputs"] == [str(out)] and doc["summary"]["patterns"] == 2 and out.is_file()
    doc = json_of(run_cli("plot", str(out), "-o", str(tmp_path / "p.png"), "--json"), "plot")
    assert doc["inputs"] == [str(out)] and doc["outputs"] == [str(tmp_path / "p.png")]
    doc = json_of(run_cli("validate", str(small_export), "--json"), "validate")
    assert doc["inputs"] == [str(small_export)] and doc["summary"]["passed"]
    doc = json_of(run_cli("extract", str(footage), "-o", str(tmp_path / "f.json"), "--samples", "15", "--json"),
                  "extract")
    assert doc["warnings"] == ["--samples is deprecated and goes in the next release; it is --background-frames now "
                               "(the same value)"]
    assert doc["summary"]["clips"] == 3 and doc["outputs"] == [str(tmp_path / "f.json")]


def test_a_closed_pipe_ends_quietly_with_exit_0(footage, extracted):
    read, write = os.pipe()
    os.close(read)  # the reader is gone before the command writes: as `| head -1` once it has its line
    try:
        r = subprocess.run([sys.executable, "-m", "leafusd.cli", "compare", "--json", str(extracted),
                            str(footage / "truth.json")], stdout=write, stderr=subprocess.PIPE, text=True)
    finally:
        os.close(write)
    assert r.returncode == 0 and r.stderr == ""


# ----------------------------------------------------------------------------------------- the overwrite rule
def test_render_to_a_folder_of_frames_refuses_without_force_and_leaves_no_old_frame(small_export, tmp_path):
    glb, frames = small_export / "autumn_street.glb", tmp_path / "frames"
    r = run_cli("render", str(glb), "-o", str(frames), "--frames", "0:3", "--size", "32x18", "--quiet")
    assert r.returncode == 0, r.stderr
    (frames / "notes.txt").write_text("mine")
    r = run_cli("render", str(glb), "-o", str(frames), "--frames", "1", "--size", "32x18")
    assert r.returncode == 2 and r.stderr.endswith(
        f"{frames}: already holds 3 frames (frame_00000.png, frame_00001.png, frame_00002.png); pass --force to "
        "replace them\n"), r.stderr  # every name up to four, then how many more (files.publish.refuse_filled)
    assert len(list(frames.glob("frame_*.png"))) == 3
    r = run_cli("render", str(glb), "-o", str(frames), "--frames", "1", "--size", "32x18", "--force", "--quiet")
    assert r.returncode == 0, r.stderr
    assert sorted(p.name for p in frames.iterdir()) == ["frame_00001.png", "notes.txt"]


def test_a_file_output_that_names_a_folder_is_refused(extracted, tmp_path):
    (tmp_path / "dir").mkdir()
    for command, source in (("extract", str(extracted.parent)), ("learn", str(extracted))):
        for out in (str(tmp_path / "dir"), str(tmp_path / "new") + "/"):
            r = run_cli(command, source, "-o", out)
            assert r.returncode == 2 and "is a folder; -o names the file to write" in r.stderr, (command, r.stderr)
    assert list((tmp_path / "dir").iterdir()) == [] and not (tmp_path / "new").exists()


def test_learn_takes_force_and_replaces_its_file(extracted, tmp_path):
    out = tmp_path / "p.json"
    out.write_text("old")
    r = run_cli("learn", str(extracted), "-o", str(out), "--networks", "2", "--steps", "100", "--force")
    assert r.returncode == 0, r.stderr
    assert json.loads(out.read_text())["format"] == "leafusd.patterns"


# ------------------------------------------------------------------------------------------------- messages
def test_extract_and_learn_summaries_count_in_the_singular(footage, tmp_path):
    clip = sorted(footage.glob("clip_*"))[0]
    r = run_cli("extract", str(clip), "-o", str(tmp_path / "f.json"))
    assert r.returncode == 0, r.stderr
    assert "wrote 1 sequence (" in r.stdout and "from 1 clip to" in r.stdout
    r = run_cli("learn", str(tmp_path / "f.json"), "-o", str(tmp_path / "p.json"), "--networks", "1", "--steps",
                "100", "--subset", "1")
    assert r.returncode == 0 and "wrote 1 pattern of 70 neurons, learned from 1 sequence, to" in r.stdout


def test_a_gif_reports_its_own_size(small_export, tmp_path):
    gif = tmp_path / "x.gif"
    r = run_cli("render", str(small_export / "autumn_street.glb"), "-o", str(gif), "--size", "1280x720", "--frames",
                "0:2")
    assert r.returncode == 0, r.stderr
    with Image.open(gif) as im:
        w, h = im.size
    assert (w, h) == (480, 270) and f"{gif} (a 480x270 preview)" in r.stdout and "at 1280x720" in r.stdout


def test_a_gltf_only_export_names_no_instancing_and_takes_the_scene_as_input(tmp_path):
    r = run_cli("export", str(SCENE), "-o", str(tmp_path / "out"), "--format", "glb", "--leaves", "3",
                "--duration", "0.2", "--instancing", "pointinstancer")
    assert r.returncode == 0, r.stderr
    assert "wrote autumn_street.glb to" in r.stdout and "3 leaves, 6 frames at 30 fps" in r.stdout
    assert "pointinstancer" not in r.stdout and "(" not in r.stdout.split("fps")[1]
    r = run_cli("plot", "--scene", str(SCENE), "-o", str(tmp_path / "t.png"), "--limit", "5")
    assert r.returncode == 0 and (tmp_path / "t.png").stat().st_size > 0, r.stderr


def test_progress_on_a_pipe_is_a_line_now_and_then():
    class Clock:
        now = 0.0

        def __call__(self):
            return self.now

    class Stream(list):
        def write(self, text):
            self.append(text)

        def flush(self):
            pass

    clock, stream = Clock(), Stream()
    lines = terminal.ProgressLines("synth", stream, clock=clock)
    for t, done in ((0.5, 1), (1.2, 2), (3.0, 3), (6.3, 4), (6.4, 5)):
        clock.now = t
        lines(done, 5)
    assert "".join(stream).splitlines() == ["leafusd synth: 2/5", "leafusd synth: 4/5", "leafusd synth: 5/5"]
    quick = terminal.ProgressLines("learn", Stream(), clock=Clock())
    quick(3, 3)  # done within the first second: no line
    assert quick.stream == []


def test_synth_on_a_pipe_shows_progress_on_stderr(tmp_path):
    r = run_cli("synth", "-o", str(tmp_path / "f"), "--clips", "2", "--size", "160x140", "--jobs", "1")
    assert r.returncode == 0, r.stderr
    assert "leafusd synth: 2/2" in r.stderr.splitlines()  # its work lasts over a second even on a quiet machine


def test_learn_says_when_it_compiles_the_kernel(extracted, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(som, "kernel_needs_compile", lambda: True)
    argv = ["learn", str(extracted), "-o", str(tmp_path / "p.json"), "--networks", "1", "--steps", "100"]
    assert cli.main(argv) == 0
    assert "leafusd learn: compiling the SOM kernel once, ~20 s" in capsys.readouterr().err
    assert cli.main([*argv, "--quiet"]) == 0
    assert capsys.readouterr().err == ""


KERNEL = "from leafusd.jit import njit\n\n@njit(cache=True)\ndef twice(x):\n    return 2 * x\n"


def test_a_cold_numba_cache_is_told_from_a_warm_one(tmp_path):
    (tmp_path / "kernel_for_test.py").write_text(KERNEL)
    code = ("import sys\nsys.path.insert(0, sys.argv[1])\nfrom leafusd import jit\nimport kernel_for_test as k\n"
            "print(jit.cache_is_cold(k.twice))\nk.twice(2)\nprint(jit.cache_is_cold(k.twice))")
    env = {**os.environ, "NUMBA_CACHE_DIR": str(tmp_path / "cache")}
    runs = [subprocess.run([sys.executable, "-c", code, str(tmp_path)], capture_output=True, text=True, env=env,
                           cwd=ROOT) for _ in range(2)]
    assert [r.stdout.split() for r in runs] == [["True", "False"], ["False", "False"]], runs[0].stderr
    assert jit.cache_is_cold(object()) is False


def test_the_core_summaries_count_in_the_right_number():
    from leafusd.text import plural
    from leafusd.validate import Finding, report_text

    assert [plural(1, "clip"), plural(0, "clip"), plural(2, "sequence")] == ["1 clip", "0 clips", "2 sequences"]
    one = report_text([Finding("usd-validation", "a.usdc", "pass")])
    assert one.splitlines()[-1].startswith("1 check: 1 passed")
    two = report_text([Finding("usd-validation", "a.usdc", "pass"), Finding("formats-agree", "a.glb", "skip")])
    assert two.splitlines()[-1].startswith("2 checks: 1 passed, 0 failed, 1 skipped")
