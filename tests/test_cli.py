"""The command line: help with examples, exit codes, suggestions, --debug."""

import json
import os
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from leafusd import cli
from leafusd.files import jsonio, schema

from .conftest import ROOT, run_cli

COMMANDS = ["synth", "extract", "compare"]


def test_help_lists_commands_with_examples():
    r = run_cli("--help")
    assert r.returncode == 0
    for c in COMMANDS:
        assert c in r.stdout
    assert "examples:" in r.stdout


@pytest.mark.parametrize("command", COMMANDS)
def test_each_command_has_help_with_an_example(command):
    r = run_cli(command, "--help")
    assert r.returncode == 0 and "example:" in r.stdout and f"leafusd {command}" in r.stdout


def test_unknown_command_suggests_the_closest():
    r = run_cli("extrat", "x")
    assert r.returncode == 2 and "did you mean 'extract'?" in r.stderr


def test_unknown_option_suggests_the_closest():
    r = run_cli("synth", "out", "--clip", "3", "--sed", "4")
    assert r.returncode == 2 and "did you mean" in r.stderr


def test_no_command_prints_help_and_exits_2():
    r = run_cli()
    assert r.returncode == 2 and "COMMAND" in r.stdout


@pytest.mark.slow
def test_debug_shows_the_traceback_and_plain_errors_do_not(tmp_path):
    plain = run_cli("extract", str(tmp_path / "missing.avi"), "-o", str(tmp_path / "f.json"), process=True)
    debug = run_cli("extract", str(tmp_path / "missing.avi"), "-o", str(tmp_path / "f.json"), "--debug", process=True)
    assert plain.returncode == debug.returncode == 2
    assert "Traceback" not in plain.stderr and "Traceback" in debug.stderr


@pytest.mark.slow
def test_compare_reports_errors(footage, extracted):
    r = run_cli("compare", str(extracted), str(footage / "truth.json"), "--json")
    assert r.returncode == 0
    table = json.loads(r.stdout)["summary"]
    assert table["tracked"]["fraction"] == 1.0 and table["cx"]["median"] < 0.3


@pytest.mark.parametrize("content, message", [
    ("", "the file is empty"),
    ("{not json", "not valid JSON"),
    ('{"format": "leafusd.patterns", "version": 1}', "not a leafusd.features file"),
    ('{"format": "leafusd.features", "version": 7, "fps": 1, "sequences": []}', "version 7 is not supported"),
    ('{"format": "leafusd.features", "version": 1, "fps": -3, "sequences": []}', "fps"),
    ('{"format": "leafusd.features", "version": 1, "fps": NaN, "sequences": []}', "NaN"),
])
def test_bad_features_files_are_named_and_explained(tmp_path, content, message):
    f = tmp_path / "bad.json"
    f.write_text(content)
    r = run_cli("compare", str(f), str(f))
    assert r.returncode == 2
    assert "bad.json" in r.stderr and message in r.stderr


def test_every_schema_is_a_valid_json_schema():
    names = sorted(p.name for p in schema.SCHEMA_DIR.glob("*.schema.json"))
    assert {"features.schema.json", "capture.schema.json"} <= set(names)
    for name in names:
        jsonschema.Draft202012Validator.check_schema(schema.load_schema(name))


@pytest.mark.slow
def test_synth_reports_what_it_wrote(tmp_path):
    r = run_cli("synth", str(tmp_path / "f"), "--clips", "1", "--seed", "3")
    assert r.returncode == 0 and "wrote 1 clip (" in r.stdout
    r = run_cli("synth", str(tmp_path / "g"), "--clips", "1", "--size", "huge")
    assert r.returncode == 2 and "argument --size: want WxH in px, e.g. 480x420" in r.stderr


def test_an_internal_error_has_its_own_exit_code_and_asks_for_a_report(monkeypatch, capsys):
    from leafusd import cli

    def broken(args):
        raise ZeroDivisionError("division by zero")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    parser.commands["compare"].set_defaults(func=broken)
    assert cli.main(["compare", "a.json", "b.json"]) == 3
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError: division by zero" in err and "please report it" in err
    assert "Traceback" not in err


@pytest.mark.slow
def test_debug_works_before_and_after_the_command(tmp_path):
    for args in (["--debug", "extract"], ["extract", "--debug"]):
        r = run_cli(*args, str(tmp_path / "missing.avi"), "-o", str(tmp_path / "f.json"), process=True)
        assert r.returncode == 2 and "Traceback" in r.stderr, args
    r = run_cli("extract", str(tmp_path / "missing.avi"), "-o", str(tmp_path / "f.json"), process=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr


def test_the_core_names_its_parameters_and_the_cli_shows_the_option(tmp_path):
    from leafusd import learn
    from leafusd.errors import InputError

    features = jsonio.read(ROOT / "samples" / "features" / "maple_small.json", "leafusd.features")
    with pytest.raises(InputError, match=r"^neurons must be an integer >= 2; got 1$") as err:
        learn.learn(features, neurons=1)
    assert err.value.parameter == "neurons"
    r = run_cli("learn", str(ROOT / "samples" / "features" / "maple_small.json"), "-o", str(tmp_path / "p.json"),
                "--neurons", "1")
    assert r.returncode == 2 and "error: --neurons must be an integer >= 2; got 1" in r.stderr
    r = run_cli("learn", str(ROOT / "samples" / "features" / "maple_small.json"), "-o", str(tmp_path / "p.json"),
                "--alpha", "0")
    assert r.returncode == 2 and "error: --alpha must be > 0" in r.stderr


def test_as_option_rewrites_only_the_parameter_it_is_told(tmp_path):
    from leafusd import cli
    from leafusd.errors import InputError

    export = cli.build_parser().commands["export"]
    force = InputError(f"{tmp_path}/force/x: already holds a.usda; pass force=True to overwrite", parameter="force")
    assert cli.as_option(force, export) == f"{tmp_path}/force/x: already holds a.usda; pass --force to overwrite"
    assert cli.as_option(InputError("name 'a/b': a stem", parameter="name"), export) == "--name 'a/b': a stem"
    assert cli.as_option(InputError("steps must be > 0", parameter="steps"), export) == "steps must be > 0"
    assert cli.as_option(InputError("formats: none"), export) == "formats: none"
    patterns = InputError("patterns/x.toml: names no patterns file; pass patterns=PATH", parameter="patterns")
    plot = cli.build_parser().commands["plot"]
    assert cli.as_option(patterns, plot) == "patterns/x.toml: names no patterns file; pass --patterns"


@pytest.mark.slow
def test_synth_takes_o_like_every_command_and_prints_json(tmp_path):
    r = run_cli("synth", "-o", str(tmp_path / "a"), "--clips", "1", "--seed", "3", "--json")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    summary = doc["summary"]
    assert summary["clips"] == 1 and summary["folder"] == str(tmp_path / "a")
    assert sorted((tmp_path / "a").iterdir()) == sorted(Path(o) for o in doc["outputs"])
    r = run_cli("synth", str(tmp_path / "b"), "-o", str(tmp_path / "c"), "--clips", "1")
    assert r.returncode == 2 and "two output folders" in r.stderr and not (tmp_path / "c").exists()
    r = run_cli("synth", "--clips", "1")
    assert r.returncode == 2 and "-o OUT_DIR" in r.stderr


@pytest.mark.parametrize("command", ["synth", "extract", "compare", "learn", "export", "plot", "render", "validate",
                                     "demo"])
def test_every_command_with_a_summary_takes_json_and_quiet(command):
    r = run_cli(command, "--help")
    assert r.returncode == 0 and "--json" in r.stdout and "--quiet" in r.stdout


#: What building the parser must not load: each costs a command's start 0.05-0.3 s, whether it uses it or not.
HEAVY = ("cv2", "numpy", "numba", "scipy", "pxr", "matplotlib", "PIL", "pygltflib", "jsonschema", "jsonschema_rs")


def test_building_the_parser_loads_no_heavy_module():
    code = ("import sys\nimport leafusd.cli\n"
            "leafusd.cli.build_parser().parse_args(['learn', 'f.json', '-o', 'p.json'])\n"
            f"print(sorted({{m.split('.')[0] for m in sys.modules}} & set({HEAVY!r})))")
    r = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                       env=dict(os.environ, PYTHONPATH=str(ROOT)))
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"


def test_the_parser_offers_what_the_core_takes():
    """The parser's choices come from leafusd.choices; the core's tables must hold the same names."""
    from leafusd import choices, export, extract, synth
    from leafusd.cli import build_parser
    from leafusd.exchange import layout
    from leafusd.files import video

    assert set(synth.KINDS) == set(choices.KINDS)
    assert set(extract.BACKGROUNDS) == set(choices.BACKGROUNDS)
    assert video.CODECS is choices.CODECS and layout.INSTANCING is choices.INSTANCING
    assert export.PACKAGES is choices.PACKAGES and extract.SHADOW_CHROMA == choices.SHADOW_CHROMA == 0.15
    offered = {(name, a.dest): sorted(a.choices) for name, p in build_parser().commands.items() for a in p.actions
               if a.choices and not isinstance(a.choices, dict)}
    assert offered[("synth", "kind")] == sorted(synth.KINDS)
    assert offered[("synth", "codec")] == sorted(video.CODECS)
    assert offered[("extract", "background")] == sorted(extract.BACKGROUNDS)
    assert offered[("export", "instancing")] == sorted(layout.INSTANCING)
    assert offered[("export", "package")] == sorted(export.PACKAGES)


def test_the_command_exits_with_mains_code_and_leaves_the_objects_to_the_os(tmp_path, capsys):
    import gc

    try:
        with pytest.raises(SystemExit) as exit_:
            cli.run(["learn", str(tmp_path / "missing.json"), "-o", str(tmp_path / "p.json")])
        assert exit_.value.code == 2
        assert gc.get_freeze_count() > 0  # frozen: the exit does not free them a cycle at a time
        assert "missing.json: no such file" in capsys.readouterr().err
    finally:
        gc.unfreeze()


@pytest.mark.parametrize(("args", "message"), [
    (["synth", "-o", "{tmp}/out", "--clips", "1", "--seed", "-1"], "--seed must be a non-negative integer; got -1"),
    (["learn", "{samples}/features/maple_small.json", "-o", "{tmp}/out/p.json", "--seed", "-1"],
     "--seed must be a non-negative integer; got -1"),
    (["demo", "-o", "{tmp}/out", "--seed", "-1"], "--seed must be a non-negative integer; got -1"),
    (["export", "{samples}/patterns/maple.json", "-o", "{tmp}/out", "--seed", "-1"],
     "--seed must be a non-negative integer; got -1"),
    (["extract", "{data}/cycles", "-o", "{tmp}/out/f.json", "--exposure", "1.5"],
     "--exposure is a share of the frame interval, from 0 to 1; got 1.5"),
    (["extract", "{data}/cycles", "-o", "{tmp}/out/f.json", "--exposure", "nan"],
     "--exposure is a share of the frame interval, from 0 to 1; got nan"),
    (["extract", "{data}/cycles", "-o", "{tmp}/out/f.json", "--roi=-1,0,100,100"],
     "--roi must be x, y, w, h with x and y at least 0 and w and h at least 16 px; got (-1, 0, 100, 100)"),
    (["extract", "{data}/cycles", "-o", "{tmp}/out/f.json", "--roi", "0,0,100,15"],
     "--roi must be x, y, w, h with x and y at least 0 and w and h at least 16 px; got (0, 0, 100, 15)"),
])
def test_the_core_checks_the_ranges_and_names_the_option_and_the_value(tmp_path, args, message):
    """The CLI parses; the range is checked once, by the core, whose message the CLI shows with the option."""
    where = {"tmp": tmp_path, "samples": ROOT / "samples", "data": ROOT / "tests" / "data"}
    r = run_cli(*(a.format(**where) for a in args))
    assert r.returncode == 2 and f"leafusd {args[0]}: error: " in r.stderr and message in r.stderr, r.stderr
    assert "usage:" not in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()  # refused before anything is written


def test_the_options_a_command_passes_on_are_its_core_functions_parameters():
    import inspect

    from leafusd import demo, export, extract, learn, preview, render, synth, validate

    core = {"synth": [synth.synthesize], "extract": [extract.extract], "learn": [learn.learn],
            "export": [export.export], "render": [render.render], "validate": [validate.validate, validate.checks],
            "demo": [demo.demo], "preview": [preview.serve]}
    commands = cli.build_parser().commands
    for name, functions in core.items():
        passed = commands[name].keywords["core"]
        assert passed, name
        for f in functions:
            assert set(passed) <= set(inspect.signature(f).parameters), (name, f.__name__)
    assert commands["export"].keywords["scene"] == ["leaves", "layers", "fps", "duration", "seed"]
    assert "alpha0" in commands["learn"].keywords["core"] and "formats" in commands["export"].keywords["core"]


def test_a_mistyped_option_of_a_group_or_a_parent_is_suggested_too():
    for typed, meant in (("--tonee", "--tone"), ("--wall-levle", "--wall-level"), ("--quite", "--quiet")):
        r = run_cli("synth", "-o", "x", typed)
        assert r.returncode == 2 and f"(did you mean '{meant}'?)" in r.stderr, (typed, r.stderr)
