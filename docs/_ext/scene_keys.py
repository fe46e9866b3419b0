"""``{scene-keys}``: the table of every scene key, generated at build time from schemas/scene.schema.json.

Each row is a key as a scene file spells it (``camera.fov``, ``species[].sprite_back``), its TOML type, its
default and the schema's description, so the scenes page lists exactly the keys that ``leafusd export`` accepts.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from docutils import nodes
from docutils.parsers.rst import Directive, directives

SCHEMA = Path(__file__).resolve().parents[2] / "schemas" / "scene.schema.json"


def keys(schema: dict, prefix: str = "") -> list[tuple[str, dict, bool]]:
    """Every leaf key of ``schema``'s objects, dotted, in the schema's order, and whether its table requires it;
    an array of tables gets ``[]``."""
    rows = []
    for name, spec in schema.get("properties", {}).items():
        key = prefix + name
        if spec.get("type") == "object":
            rows.extend(keys(spec, key + "."))
        elif spec.get("type") == "array" and spec.get("items", {}).get("type") == "object":
            rows.extend(keys(spec["items"], key + "[]."))
        else:
            rows.append((key, spec, name in schema.get("required", ())))
    return rows


def number(value: float) -> str:
    return str(int(value)) if float(value).is_integer() else json.dumps(value)


def toml_type(spec: dict) -> str:
    """How the value is written in TOML."""
    if "enum" in spec:
        return " | ".join(f'"{v}"' for v in spec["enum"])
    kind = spec.get("type")
    if kind == "array":
        item = spec["items"].get("type", "value")
        count = spec.get("minItems") if spec.get("minItems") == spec.get("maxItems") else None
        return f"[{item}] × {count}" if count else f"[{item}, …]"
    bounds = []
    for word, sign in (("minimum", "≥"), ("exclusiveMinimum", ">"), ("maximum", "≤"), ("exclusiveMaximum", "<")):
        if word in spec:
            bounds.append(f"{sign} {number(spec[word])}")
    return kind + (f" ({', '.join(bounds)})" if bounds else "")


def text_nodes(text: str) -> list[nodes.Node]:
    """The schema's Markdown-ish text: `code` spans become literals."""
    parts = re.split(r"`([^`]+)`", text)
    return [nodes.literal(p, p) if i % 2 else nodes.Text(p) for i, p in enumerate(parts) if p]


def cell(*content: nodes.Node) -> nodes.entry:
    return nodes.entry("", nodes.paragraph("", "", *content))


class SceneKeys(Directive):
    """The table. Option ``:schema:`` names another schema file, relative to the repository root."""

    option_spec = {"schema": directives.unchanged}

    def run(self) -> list[nodes.Node]:
        path = SCHEMA.parents[1] / self.options["schema"] if "schema" in self.options else SCHEMA
        self.state.document.settings.record_dependencies.add(str(path))
        schema = json.loads(path.read_text(encoding="utf-8"))
        group = nodes.tgroup(cols=4)
        for width in (22, 18, 12, 48):
            group += nodes.colspec(colwidth=width)
        head = nodes.row()
        for title in ("key", "type", "default", "what it is"):
            head += cell(nodes.Text(title))
        group += nodes.thead("", head)
        body = nodes.tbody()
        for key, spec, required in keys(schema):
            row = nodes.row(ids=[nodes.make_id("scene-key-" + key)])
            row += cell(nodes.literal(key, key))
            row += cell(nodes.Text(toml_type(spec)))
            if "default" in spec:
                default = json.dumps(spec["default"])
                row += cell(nodes.literal(default, default))
            else:
                row += cell(nodes.Text("required" if required else "—"))
            row += cell(*text_nodes(spec.get("description", "")))
            body += row
        group += body
        table = nodes.table("", group, classes=["scene-keys"])
        return [table]


def setup(app):
    app.add_directive("scene-keys", SceneKeys)
    return {"version": "1", "parallel_read_safe": True, "parallel_write_safe": True}
