"""Rewrite imports for the move of file I/O out of leafusd.exchange into leafusd.files (issue 24).

    python tools/files_rewrite.py FILE...        # rewrites in place; then: ruff check --fix --select I,F401 FILE...

Mapping (old -> new):
    leafusd.exchange.image    -> leafusd.files.image
    leafusd.exchange.video    -> leafusd.files.video
    leafusd.exchange.gif      -> leafusd.files.gif
    leafusd.exchange.confine  -> leafusd.files.confine
    leafusd.exchange.jsonio   -> leafusd.files.jsonio  (read, write, parse, dumps, loads)
        .atomic_path .atomic_write_bytes .remove_stale .no_space .write_error .finish_temp .mount_point
                              -> leafusd.files.atomic
        .validate .check_schema .accepts .first_error .load_schema .validator .fast_validator_class
        .SCHEMA_DIR .FORMATS  -> leafusd.files.schema
        .rounded              -> leafusd.numeric
Both ``from X.jsonio import name`` and ``jsonio.name`` are rewritten (the latter gets ``schema``/``atomic``/``numeric``
imported beside ``jsonio``; ruff's F401 fix then drops what is unused). Relative imports stay relative.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

MODULES = {f"leafusd.exchange.{m}": f"leafusd.files.{m}" for m in ("image", "video", "gif", "confine", "jsonio")}
HOME = {
    **dict.fromkeys(("atomic_path", "atomic_write_bytes", "remove_stale", "no_space", "write_error", "finish_temp",
                     "mount_point"), "leafusd.files.atomic"),
    **dict.fromkeys(("validate", "check_schema", "accepts", "first_error", "load_schema", "validator",
                     "fast_validator_class", "SCHEMA_DIR", "FORMATS"), "leafusd.files.schema"),
    "rounded": "leafusd.numeric",
}
#: Files already moved: they resolve their relative imports from where they were (so run this once on them).
MOVED_FROM = {f"leafusd/files/{m}.py": f"leafusd.exchange.{m}" for m in ("image", "video", "gif", "confine")}


def module_name(rel: str) -> str | None:
    if not rel.startswith("leafusd/"):
        return None
    parts = rel[:-3].split("/")
    return ".".join(parts)


def package_of(rel: str, name: str) -> str:
    return name if rel.endswith("__init__.py") else name.rpartition(".")[0]


def resolve(node: ast.ImportFrom, package: str | None) -> str:
    if not node.level or package is None:  # outside the package a relative import is left as it is
        return "." * node.level + (node.module or "")
    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
    return ".".join(anchor + ([node.module] if node.module else []))


def spell(target: str, package: str | None, relative: bool) -> str:
    if not relative or package is None:
        return target
    p, t = package.split("."), target.split(".")
    k = 0
    while k < min(len(p), len(t)) and p[k] == t[k]:
        k += 1
    return "." * (len(p) - k + 1) + ".".join(t[k:])


def rewrite(path: Path, root: Path) -> bool:
    rel = path.resolve().relative_to(root).as_posix()
    src = path.read_text()
    tree = ast.parse(src)
    name = module_name(rel)
    package_new = package_of(rel, name) if name else None
    old_name = MOVED_FROM.get(rel, name)
    package_old = package_of(rel, old_name) if old_name else None
    moved = rel in MOVED_FROM
    used = {m.group(1) for m in re.finditer(r"(?<![.\w])jsonio\.(\w+)\b", src)}
    extra = sorted({HOME[u] for u in used if u in HOME})
    lines = src.splitlines(keepends=True)
    edits = []  # (first line, last line, new text)
    for node in ast.walk(tree):
        if not isinstance(node, ast.ImportFrom):
            continue
        absolute = resolve(node, package_old)
        groups: dict[str, list[str]] = {}
        changed = False
        for alias in node.names:
            spelled = alias.name + (f" as {alias.asname}" if alias.asname else "")
            target = absolute
            if absolute == "leafusd.exchange.jsonio":
                target = HOME.get(alias.name, "leafusd.files.jsonio")
            elif absolute in MODULES:
                target = MODULES[absolute]
            elif absolute in ("leafusd.exchange", "leafusd.files") and f"leafusd.exchange.{alias.name}" in MODULES:
                target = "leafusd.files"
                if alias.name == "jsonio" and not alias.asname:
                    for home in extra:
                        mod, _, leaf = home.rpartition(".")
                        groups.setdefault(mod, []).append(leaf)
            changed |= target != absolute
            groups.setdefault(target, []).append(spelled)
        if not changed and not moved:
            continue
        first, last = node.lineno - 1, node.end_lineno - 1
        indent = lines[first][: len(lines[first]) - len(lines[first].lstrip())]
        comment = re.search(r"(\s+#.*)$", lines[last].rstrip("\n"))
        tail = comment.group(1) if comment else ""
        text = "".join(f"{indent}from {spell(t, package_new, node.level > 0)} import {', '.join(dict.fromkeys(n))}"
                       f"{tail}\n" for t, n in groups.items())
        edits.append((first, last, text))
    for first, last, text in sorted(edits, reverse=True):
        lines[first : last + 1] = [text]
    out = "".join(lines)
    out = re.sub(r"(?<![.\w])jsonio\.(\w+)\b", lambda m: f"{HOME[m.group(1)].rpartition('.')[2]}.{m.group(1)}"
                 if m.group(1) in HOME else m.group(0), out)
    out = strings(out)
    if extra:
        bound = {n.id for n in ast.walk(tree) if isinstance(n, ast.Name) and isinstance(n.ctx, ast.Store)}
        bound |= {a.arg for n in ast.walk(tree) if isinstance(n, ast.arguments)
                  for a in [*n.args, *n.kwonlyargs, *n.posonlyargs]}
        for home in extra:
            if home.rpartition(".")[2] in bound:
                print(f"WARNING {rel}: binds {home.rpartition('.')[2]!r} itself: check by hand", file=sys.stderr)
    if out != src:
        path.write_text(out)
        return True
    return False


def strings(text: str) -> str:
    """Dotted names and paths in docstrings, comments and strings ("module:function" references too)."""
    text = re.sub(r"leafusd\.exchange\.jsonio([.:])(\w+)",
                  lambda m: f"{HOME.get(m.group(2), 'leafusd.files.jsonio')}{m.group(1)}{m.group(2)}", text)
    text = re.sub(r"leafusd\.exchange\.(image|video|gif|confine|jsonio)\b", r"leafusd.files.\1", text)
    text = re.sub(r"leafusd/exchange/(image|video|gif|confine|jsonio)\.py", r"leafusd/files/\1.py", text)

    def split(m: re.Match) -> str:  # an import in code held in a string (a child process's script)
        names = [n.strip() for n in m.group(2).split(",")]
        moved = [n for n in names if f"leafusd.exchange.{n}" in MODULES]
        kept = [n for n in names if n not in moved]
        parts = [f"from leafusd.exchange import {', '.join(kept)}"] * bool(kept)
        parts += [f"from leafusd.files import {', '.join(moved)}"] * bool(moved)
        return m.group(1) + ("\n" + m.group(1)).join(parts)

    text = re.sub(r"(?m)^([ \t]*)from leafusd\.exchange import ([\w, ]+)$", split, text)
    return re.sub(r"from leafusd\.exchange import (image|video|gif|confine|jsonio)(?=\\n)", r"from leafusd.files import \1",
                  text)


if __name__ == "__main__":
    root = Path.cwd().resolve()
    for arg in sys.argv[1:]:
        p = Path(arg)
        if p.suffix == ".py":
            changed = rewrite(p, root)
        else:
            before = p.read_text()
            after = strings(before)
            changed = after != before
            if changed:
                p.write_text(after)
        if changed:
            print(p)
