"""The documentation is built and kept true: the site builds with no warning, its CLI reference lists every option
of every command and its scenes page every key of the scene schema, the README stays short, its links resolve, and
its example scene is one that ``leafusd export`` accepts."""

from __future__ import annotations

import argparse
import html
import json
import os
import re
import subprocess
import sys
import tomllib
from html.parser import HTMLParser
from pathlib import Path

import pytest

from leafusd.cli import build_parser

from .conftest import ROOT, run_cli

DOCS = ROOT / "docs"
README = ROOT / "README.md"
README_LIMIT = 12 * 1024


@pytest.fixture(scope="session")
def site(tmp_path_factory) -> Path:
    """The site, built once per session as `make docs` builds it (warnings are errors)."""
    out = tmp_path_factory.mktemp("docs") / "html"
    r = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-n", "-q", "-b", "html",
                        str(DOCS), str(out)], capture_output=True, text=True, cwd=ROOT,
                       env={**os.environ, "PYTHONPATH": str(ROOT)})
    assert r.returncode == 0 and "WARNING" not in r.stderr, r.stderr[-4000:]
    return out


class _Sections(HTMLParser):
    """The text of every ``<section id=...>``, nested sections' text included."""

    def __init__(self) -> None:
        super().__init__()
        self.open: list[str | None] = []
        self.text: dict[str, list[str]] = {}

    def handle_starttag(self, tag, attrs):
        if tag == "section":
            ident = dict(attrs).get("id")
            self.open.append(ident)
            if ident:
                self.text.setdefault(ident, [])

    def handle_endtag(self, tag):
        if tag == "section" and self.open:
            self.open.pop()

    def handle_data(self, data):
        for ident in self.open:
            if ident:
                self.text[ident].append(data)


def sections(page: Path) -> dict[str, str]:
    parser = _Sections()
    parser.feed(page.read_text(encoding="utf-8"))
    return {k: html.unescape("".join(v)) for k, v in parser.text.items()}


def _subcommands(parser: argparse.ArgumentParser) -> dict[str, argparse.ArgumentParser]:
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return dict(action.choices)
    return {}


def _names(parser: argparse.ArgumentParser) -> list[str]:
    """What the reference must show of a parser: every option string and every positional's name."""
    names = []
    for action in parser._actions:
        if isinstance(action, (argparse._HelpAction, argparse._SubParsersAction)):
            continue
        names.extend(action.option_strings or [action.metavar or action.dest])
    return names


def undocumented_options(parser: argparse.ArgumentParser, page: Path) -> list[str]:
    """``COMMAND OPTION`` for every option (and positional) of every subcommand, walking the parser, that the
    built CLI page does not list in that command's section."""
    text = sections(page)
    missing = [f"leafusd {name}" for name in _names(parser) if name not in text.get("leafusd-named-arguments", "")
               + text.get("leafusd-positional-arguments", "")]
    for command, sub in _subcommands(parser).items():
        section = text.get(f"leafusd-{command}")
        if section is None:
            missing.append(f"{command} (no section)")
            continue
        missing += [f"{command} {name}" for name in _names(sub) if not re.search(rf"(?<![\w-]){re.escape(name)}"
                                                                                rf"(?![\w-])", section)]
    return missing


@pytest.mark.slow
def test_the_cli_reference_lists_every_option_of_every_command(site):
    parser = build_parser()
    assert len(_subcommands(parser)) >= 10
    assert undocumented_options(parser, site / "cli.html") == []


@pytest.mark.slow
def test_an_option_missing_from_the_reference_is_caught(site):
    parser = build_parser()
    _subcommands(parser)["render"].add_argument("--not-in-the-docs", help="an option the built site never saw")
    parser.add_argument("--nor-this")
    assert undocumented_options(parser, site / "cli.html") == ["leafusd --nor-this", "render --not-in-the-docs"]


def schema_keys(schema: dict, prefix: str = "") -> list[str]:
    """Every key of a scene file as the docs spell it: dotted by table, ``[]`` for an array of tables."""
    found = []
    for name, spec in schema["properties"].items():
        if "properties" in spec:
            found += schema_keys(spec, f"{prefix}{name}.")
        elif "properties" in spec.get("items", {}):
            found += schema_keys(spec["items"], f"{prefix}{name}[].")
        else:
            found.append(prefix + name)
    return found


def undocumented_keys(schema: dict, page: Path) -> list[str]:
    """The schema's keys that the page's key table (the generated one) does not list."""
    tables = re.findall(r"<table[^>]*scene-keys.*?</table>", page.read_text(encoding="utf-8"), re.S)
    assert len(tables) == 1
    text = tables[0]
    return [k for k in schema_keys(schema) if f"<code class=\"docutils literal notranslate\">{html.escape(k)}</code>"
            not in text and f"<span class=\"pre\">{html.escape(k)}</span>" not in text]


@pytest.mark.slow
def test_the_scenes_page_lists_every_key_of_the_schema(site):
    schema = json.loads((ROOT / "schemas" / "scene.schema.json").read_text())
    keys = schema_keys(schema)
    # the keys the README once left out or misplaced
    assert {"species[].sprite_back", "wind.gust_duration", "patterns", "ground.landing"} <= set(keys)
    assert "landing" not in keys
    assert undocumented_keys(schema, site / "scenes.html") == []


@pytest.mark.slow
def test_a_key_missing_from_the_scenes_page_is_caught(site):
    schema = json.loads((ROOT / "schemas" / "scene.schema.json").read_text())
    schema["properties"]["wind"]["properties"]["swirl"] = {"type": "number"}
    schema["properties"]["species"]["items"]["properties"]["hue"] = {"type": "number"}
    assert undocumented_keys(schema, site / "scenes.html") == ["wind.swirl", "species[].hue"]


def test_the_readme_is_short():
    assert len(README.read_bytes()) <= README_LIMIT, f"README.md is {len(README.read_bytes())} bytes"


LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


def test_the_readmes_relative_links_resolve():
    targets = [t for t in LINK.findall(README.read_text()) if not re.match(r"[a-z]+:", t) and not t.startswith("#")]
    assert len(targets) >= 15  # the GIF, the docs pages, the licences' READMEs
    assert [t for t in targets if not (ROOT / t.partition("#")[0]).exists()] == []


def test_pages_for_users_do_not_link_into_the_tests():
    pages = [README, *DOCS.glob("*.md")]
    assert len(pages) >= 12
    linked = {p.name: t for p in pages for t in LINK.findall(p.read_text()) if "tests/" in t}
    assert linked == {}


def scene_block(text: str) -> str:
    blocks = re.findall(r"```toml\n(.*?)```", text, re.S)
    assert blocks, "no TOML example"
    return blocks[0]


@pytest.mark.parametrize(("page", "leaves", "frames"), [("README.md", 150, 180), ("docs/scenes.md", 150, 180),
                                                     ("docs/tutorial.md", 300, 240)])
@pytest.mark.slow
def test_the_example_scene_exports(page, leaves, frames, tmp_path):
    """The page's scene, saved beside the samples (and the tutorial's patterns.json) as the page says, is one that
    export accepts as it is."""
    scene = scene_block((ROOT / page).read_text())
    (tmp_path / "samples").symlink_to(ROOT / "samples")
    (tmp_path / "patterns.json").symlink_to(ROOT / "samples" / "patterns" / "maple.json")
    (tmp_path / "my_street.toml").write_text(scene)
    if page == "README.md":
        assert len(scene.strip().splitlines()) <= 16
    r = run_cli("export", "--scene", str(tmp_path / "my_street.toml"), "-o", str(tmp_path / "out"),
                "--format", "glb", "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)["summary"]
    assert (summary["leaves"], summary["frames"]) == (leaves, frames)  # the scene's leaves, duration x 30 fps
    assert (tmp_path / "out" / "my_street.glb").stat().st_size > 100_000


@pytest.mark.parametrize("name", ["autumn_street", "cherry_blossom"])
def test_the_samples_readme_describes_the_sample_scenes(name):
    scene = tomllib.loads((ROOT / "samples" / "scenes" / f"{name}.toml").read_text())
    row = next(line for line in (ROOT / "samples" / "README.md").read_text().splitlines()
               if line.startswith(f"| `scenes/{name}.toml`"))
    layers = scene["layers"]
    assert f"{scene['leaves']} " in row and f"{layers['count']} " in row
    assert f"({layers['near']:g}-{layers['far']:g} m)" in row and f"{scene['duration']:g} s" in row
    assert f"{scene['mode']} mode" in row
