"""The command line: help with examples, exit codes, suggestions, --debug."""

import json

import jsonschema
import pytest

from leafusd.exchange import jsonio

from .conftest import run_cli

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


def test_debug_shows_the_traceback_and_plain_errors_do_not(tmp_path):
    plain = run_cli("extract", str(tmp_path / "missing.avi"), "-o", str(tmp_path / "f.json"))
    debug = run_cli("extract", str(tmp_path / "missing.avi"), "-o", str(tmp_path / "f.json"), "--debug")
    assert plain.returncode == debug.returncode == 2
    assert "Traceback" not in plain.stderr and "Traceback" in debug.stderr


def test_compare_reports_errors(footage, extracted):
    r = run_cli("compare", str(extracted), str(footage / "truth.json"), "--json")
    assert r.returncode == 0
    table = json.loads(r.stdout)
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
    names = sorted(p.name for p in jsonio.SCHEMA_DIR.glob("*.schema.json"))
    assert {"features.schema.json", "capture.schema.json"} <= set(names)
    for name in names:
        jsonschema.Draft202012Validator.check_schema(jsonio.load_schema(name))


def test_synth_reports_what_it_wrote(tmp_path):
    r = run_cli("synth", str(tmp_path / "f"), "--clips", "1", "--seed", "3")
    assert r.returncode == 0 and "wrote 1 clips" in r.stdout
    r = run_cli("synth", str(tmp_path / "g"), "--clips", "1", "--size", "huge")
    assert r.returncode == 2 and "--size must look like 480x420" in r.stderr


def test_an_internal_error_has_its_own_exit_code_and_asks_for_a_report(monkeypatch, capsys):
    from leafusd import cli

    def broken(args):
        raise ZeroDivisionError("division by zero")

    parser = cli.build_parser()
    monkeypatch.setattr(cli, "build_parser", lambda: parser)
    parser._subparsers._group_actions[0].choices["compare"].set_defaults(func=broken)
    assert cli.main(["compare", "a.json", "b.json"]) == 3
    err = capsys.readouterr().err
    assert "internal error: ZeroDivisionError: division by zero" in err and "please report it" in err
    assert "Traceback" not in err


def test_debug_works_before_and_after_the_command(tmp_path):
    for args in (["--debug", "extract"], ["extract", "--debug"]):
        r = run_cli(*args, str(tmp_path / "missing.avi"), "-o", str(tmp_path / "f.json"))
        assert r.returncode == 2 and "Traceback" in r.stderr, args
    r = run_cli("extract", str(tmp_path / "missing.avi"), "-o", str(tmp_path / "f.json"))
    assert r.returncode == 2 and "Traceback" not in r.stderr
