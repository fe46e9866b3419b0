"""Property-based fuzzing of the readers (issue 16): the features, patterns and scene readers and the glTF reader
(.gltf and .glb), fed valid files mutated as a hostile or broken file would be, either return or raise leafusd's
own :class:`~leafusd.errors.InputError` naming the file; within a time and a memory bound; and they open nothing
outside the file's folder.

Each property calls the reader as the CLI does (``learn``/``compare``, ``export``/``plot``, ``export --scene``,
``render``) and goes on to the first use the command makes of what it read (a tiny ``learn``, ``compare``'s
summary, ``build_tracks``), so a file that the reader lets through but the command then trips on counts too.

The bounds, each applied to one read (:func:`guarded`):
- time: hypothesis's ``deadline`` per example, and ``HANG`` s of wall clock after which SIGALRM stops a read that
  blocks (a FIFO, ``/dev/zero``): the deadline alone only measures a call that returns;
- memory: the process's address space may grow by at most ``MEMORY`` during the read (``RLIMIT_AS``, set from
  the size it has when the read starts): an allocation past it fails at once with MemoryError, which fails the
  property (also when a reader turned it into an InputError). Memory freed meanwhile (garbage of earlier examples
  collected) is reused first, so the bound is loose by that much. Unlike ``tracemalloc`` it sees what C code
  allocates (OpenCV, Pillow) and costs nothing, where tracemalloc made each read five times slower; and a
  runaway allocation never takes the shared machine's memory;
- confinement: an audit hook (``sys.addaudithook``, events ``open``, ``os.listdir``, ``os.scandir``) refuses
  every path outside the file's folder other than Python's and leafusd's own files (the schemas). It sees
  what Python opens: the readers under test open files only through Python (Pillow reads an image's header before
  OpenCV decodes it). A scene names its sprites and background as the user's own paths (the samples reach
  ``../sprites``), so a scene read may also open the regular files the scene itself names, and nothing else.
"""

from __future__ import annotations

import copy
import gc
import json
import os
import re
import resource
import shutil
import signal
import struct
import sys
import tomllib
from contextlib import contextmanager
from datetime import timedelta
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import Phase, given, settings
from hypothesis import strategies as st

import leafusd
from leafusd import evaluate, learn, render, scene
from leafusd.errors import InputError
from leafusd.exchange import scenefile
from leafusd.export import load_input
from leafusd.files import jsonio
from leafusd.records import check_sequences
from leafusd.resources import resource_dir

ROOT = Path(__file__).resolve().parents[1]
SAMPLES = ROOT / "samples"

#: Per example. A mutated file's read takes 2 to 40 ms on average here and 0.35 s at most (2 shared cores), so 3 s
#: is far above an honest read and far below a hang.
DEADLINE = timedelta(seconds=3)
#: Wall-clock seconds after which a read is stopped as a hang (a read blocked in open() never meets the deadline).
HANG = 20.0
#: The address space a read may add. The seed files are under 1 MB and their reads peak under 10 MB (measured
#: with tracemalloc); a mutated copy is at most a few MB, so 500 MB is far above an honest read of any of them and
#: far below the 2 GB that leafusd lets a large file's matrices take.
MEMORY = 500 * 2**20

FUZZ = settings(derandomize=True, database=None, deadline=DEADLINE, max_examples=60,
                # no explain phase: it re-runs the failing example under sys.settrace, which makes a read of pygltflib
                # take minutes and report a hang instead of the failure
                phases=[Phase.explicit, Phase.generate, Phase.shrink])  # no health check needs suppressing


def fuzz(examples: int) -> settings:
    """FUZZ with ``examples`` examples, sized so that the whole file runs in well under a minute here; the
    environment's ``LEAFUSD_FUZZ_SCALE`` multiplies them, for a longer search by hand."""
    return settings(FUZZ, max_examples=round(examples * float(os.environ.get("LEAFUSD_FUZZ_SCALE", "1"))))


# ---------------------------------------------------------------------------------------------- the bounds
class Hang(BaseException):
    """A read still running after ``HANG`` s. A BaseException, so that no reader's ``except Exception`` turns it
    into an InputError."""


class OutsideRead(BaseException):
    """A read reached a path outside its folder (raised by the audit hook before the file is opened)."""


_ALLOWED = sorted({Path(p).resolve() for p in (sys.prefix, sys.base_prefix, sys.exec_prefix,
                                               Path(leafusd.__file__).parent, resource_dir("schemas"))})
_watch: dict | None = None  # while a guarded read runs: {"roots": [folders], "files": {files}} it may open


def _inside(real: str, roots) -> bool:
    return any(real == str(r) or real.startswith(str(r) + os.sep) for r in roots)


def _audit(event: str, args: tuple) -> None:
    w = _watch
    if w is None or event not in ("open", "os.listdir", "os.scandir") or not args:
        return
    path = args[0]
    if path is None or isinstance(path, int):
        return
    try:
        name = os.fsdecode(path)
        real = os.path.realpath(name)
    except (ValueError, TypeError, OSError):
        return  # a path Python cannot open either (a NUL byte): the call itself fails
    if _inside(real, w["roots"]) or real in w["files"]:
        return
    entries = {os.path.realpath(p or ".") for p in sys.path}
    if real in entries:
        return  # the import system probing a sys.path entry (a listing, a zip check; importlib.metadata too)
    folder = os.path.dirname(real)
    if folder.endswith((".dist-info", ".egg-info")) and os.path.dirname(folder) in entries:
        return  # importlib.metadata reading an installed package's metadata (numba looks up its extensions)
    raise OutsideRead(f"{event} {name} -> {real}")


sys.addaudithook(_audit)  # hooks cannot be removed: this one does nothing unless a guarded read runs


def _address_space() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[0]) * os.sysconf("SC_PAGE_SIZE")


def _hang(signum, frame):
    raise Hang(f"the read has not returned after {HANG} s")


@contextmanager
def guarded(folder: Path, *, files=()):
    """Run a read confined to ``folder`` (and Python's and leafusd's own files, and ``files``), stopped after
    ``HANG`` s, its address space capped at its size now + ``MEMORY``."""
    global _watch
    w = {"roots": [Path(folder).resolve(), *_ALLOWED], "files": {os.path.realpath(f) for f in files}}
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _address_space() + MEMORY
    resource.setrlimit(resource.RLIMIT_AS, (cap if hard == resource.RLIM_INFINITY else min(cap, hard), hard))
    previous = signal.signal(signal.SIGALRM, _hang)
    signal.setitimer(signal.ITIMER_REAL, HANG)
    _watch = w
    try:
        yield w
    finally:
        _watch = None
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        resource.setrlimit(resource.RLIMIT_AS, (soft, hard))


def causes(error: BaseException):
    """``error`` and the exceptions it was raised from or while handling (``from None`` hides, not drops, them)."""
    while error is not None:
        yield error
        error = error.__cause__ or error.__context__


def read_or_refuse(read, path: Path, folder: Path, *, use=None, files=()) -> Any:
    """``read(path)`` under the bounds, then ``use`` of what it read (the command's next step): the result, or the
    InputError raised. The reader's must name ``path``; ``use`` takes a document, not a file, and may name what
    it likes. Any other exception, a hang, a MemoryError (also one turned into an InputError) or a read outside
    ``folder`` fails the property."""
    with guarded(folder, files=files):
        try:
            result = read(path)
        except InputError as e:
            result = e
            assert str(path) in str(e), f"the error does not name {path}: {e}"
        else:
            if use is not None:
                try:
                    use(result)
                except InputError as e:
                    result = e
    if isinstance(result, InputError):
        memory = [c for c in causes(result) if isinstance(c, MemoryError)]
        assert not memory, f"reading {path.name} ran out of its {MEMORY >> 20} MB: {result}"
    return result


# ---------------------------------------------------------------------------------------------- mutations
#: Numbers a broken or hostile file holds: zero, signs, the ends of the float and integer ranges, the limits
#: leafusd documents (3,600,000 frames, 8192 px) and one past them, glTF's component types and one that is not.
EDGE_NUMBERS = [0, -0.0, 1, -1, 2, 3, 0.5, -0.5, 1e-300, 5e-324, -1e-300, 1e300, -1e300, 1.7976931348623157e308,
                2**31 - 1, 2**31, 2**32, 2**53 + 1, 2**63 - 1, 2**63, 2**64, -(2**63), 10**30, 1e9, 3_600_000,
                3_600_001, 100_000, 8192, 8193, 65535, 5120, 5121, 5122, 5123, 5124, 5125, 5126, 34962]
#: Number tokens that no Python value writes: over the float range (json and tomllib read them as inf), over
#: Python's 4300-digit integer limit, and the non-JSON constants.
RAW_JSON_NUMBERS = ["1e400", "-1e400", "NaN", "Infinity", "-Infinity", "1" + "0" * 5000, "-0", "1E+2", "0.0e-400"]
RAW_TOML_NUMBERS = ["1e400", "-1e400", "nan", "-inf", "+inf", "1" + "0" * 5000, "0x7fffffffffffffff", "0o777",
                    "0b101", "1_000", "1979-05-27T07:32:00Z", "07:32:00", "1979-05-27"]

json_scalars = (st.none() | st.booleans() | st.integers() | st.sampled_from(EDGE_NUMBERS)
                | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=12))
json_values = st.recursive(json_scalars, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c,
                                                                                             max_size=3),
                           max_leaves=6)
toml_scalars = (st.booleans() | st.integers(-(2**63), 2**63 - 1) | st.sampled_from(EDGE_NUMBERS)
                | st.floats() | st.text(max_size=12) | st.datetimes() | st.dates() | st.times())
toml_values = st.recursive(toml_scalars, lambda c: st.lists(c, max_size=3) | st.dictionaries(st.text(max_size=6), c,
                                                                                             max_size=3),
                           max_leaves=6)
LONG = [0, 1, 2, 100, 1000, 20_000]
LONG_TABLES = [0, 1, 2, 60]
#: A mutation's kind, the subtle ones (another value, another number) more often than the others.
OPS = ["replace", "number", "number", "replace", "retype", "delete", "duplicate", "empty", "long", "unequal", "nest",
       "number"]
DEPTHS = [1, 2, 3, 64, 5000, 100_000]


class Mutator:
    """Mutations of a parsed JSON or TOML document drawn with hypothesis's ``data``. What no Python value writes
    (raw number tokens, deep nesting, duplicate keys) goes in as a placeholder string that :meth:`text` replaces in
    the serialized document."""

    def __init__(self, data, *, toml: bool = False, hostile: st.SearchStrategy | None = None,
                 hostile_keys: tuple[str, ...] = ()):
        """``hostile`` values go anywhere now and then, and mostly to the keys named ``hostile_keys``."""
        self.data, self.toml, self.hostile, self.hostile_keys = data, toml, hostile, hostile_keys
        self.raw: dict[str, str] = {}
        self.dups: dict[str, str] = {}

    def draw(self, strategy, label=None):
        return self.data.draw(strategy, label=label)

    def raw_token(self, text: str) -> str:
        key = f"zzRAW{len(self.raw)}zz"
        self.raw[key] = text
        return key

    def dup_key(self, name: str) -> str:
        key = f"zzDUP{len(self.dups)}zz"
        self.dups[key] = name
        return key

    def text(self, doc) -> str:
        s = tomli_w.dumps(doc) if self.toml else json.dumps(doc)
        for key, name in self.dups.items():
            if self.toml:
                s = s.replace(key, name if re.fullmatch(r"[A-Za-z0-9_-]+", name) else json.dumps(name))
            else:
                s = s.replace(json.dumps(key), json.dumps(name))
        for key, token in self.raw.items():
            s = s.replace(json.dumps(key), token)
        return s

    # the values a mutation puts in
    def number(self):
        raws = RAW_TOML_NUMBERS if self.toml else RAW_JSON_NUMBERS
        if self.draw(st.integers(0, 4)) == 0:
            return self.raw_token(self.draw(st.sampled_from(raws)))
        if self.toml:
            return self.draw(st.sampled_from(EDGE_NUMBERS) | st.integers(-(2**63), 2**63 - 1) | st.floats())
        return self.draw(st.sampled_from(EDGE_NUMBERS) | st.integers() | st.floats(allow_nan=False,
                                                                                   allow_infinity=False))

    def value(self):
        if self.hostile is not None and self.draw(st.booleans()):
            return self.draw(self.hostile)
        kind = self.draw(st.sampled_from(["any", "any", "number", "long string"]))
        if kind == "number":
            return self.number()
        if kind == "long string":
            return "x" * self.draw(st.sampled_from([300, 5000, 100_000]))
        return self.draw(toml_values if self.toml else json_values)

    # where a mutation applies
    @staticmethod
    def spots(node, path=()):
        """Every node's path; of a long array, its first two and last elements only (so that structure, not the
        thousands of numbers, is what a mutation mostly picks)."""
        yield path
        if isinstance(node, dict):
            for k, v in node.items():
                yield from Mutator.spots(v, (*path, k))
        elif isinstance(node, list):
            for i in (range(len(node)) if len(node) <= 4 else (0, 1, len(node) - 1)):
                yield from Mutator.spots(node[i], (*path, i))

    def mutate(self, doc, *, targets: list[tuple] = ()):
        """``doc`` after one to four mutations, each at a spot of the document or at one of ``targets`` (paths
        with ``"*"`` for any index of that list; missing tables on the way are made)."""
        doc = copy.deepcopy(doc)
        for _ in range(self.draw(st.integers(1, 3), "mutations")):
            # the document itself last (hypothesis favours the first choices); a TOML document stays a table
            spots = [p for p in self.spots(doc) if p] + ([] if self.toml else [()])
            path = None
            if targets and self.draw(st.integers(0, 3)):  # the fields the reader follows, mostly
                path = self.resolve(doc, self.draw(st.sampled_from(targets), "target"))
            if path is None:
                path = self.draw(st.sampled_from(spots), "spot")
            op = self.draw(st.sampled_from(OPS), "op")
            doc = self.apply(doc, path, op)
        return doc

    def resolve(self, doc, template: tuple) -> tuple | None:
        """A path of ``doc`` after ``template`` ("*" an index drawn from that list), with the tables it names
        made on the way; None when the document has no such place."""
        node, path = doc, []
        for n, part in enumerate(template):
            last = n == len(template) - 1
            if part == "*":
                if not isinstance(node, list) or not node:
                    return None
                part = self.draw(st.integers(0, len(node) - 1))
            if isinstance(node, dict):
                if last:
                    node.setdefault(part, 0 if self.toml else None)
                else:
                    node = node.setdefault(part, {})
            elif isinstance(node, list) and isinstance(part, int) and part < len(node):
                node = node[part]
            else:
                return None
            path.append(part)
        return tuple(path)

    @staticmethod
    def get(doc, path):
        for p in path:
            doc = doc[p]
        return doc

    def apply(self, doc, path: tuple, op: str):
        old = self.get(doc, path)
        parent = self.get(doc, path[:-1]) if path else None
        if op == "delete" and path:
            del parent[path[-1]]
            return doc
        if op == "duplicate" and path:
            twin = copy.deepcopy(old) if self.draw(st.booleans()) else self.value()
            if isinstance(parent, dict):
                parent[self.dup_key(path[-1])] = twin
            else:
                parent.insert(path[-1], twin)
            return doc
        if path and path[-1] in self.hostile_keys and self.draw(st.integers(0, 3)):
            new = self.draw(self.hostile)
        elif op == "number":
            new = self.number()
        elif op == "empty":
            new = self.draw(st.sampled_from([[], {}, ""]))
        elif op == "long":
            items = old if isinstance(old, list) and old else [old]
            # a long list of tables (patterns, nodes) would be a file of megabytes: as long as a real one, no more
            n = self.draw(st.sampled_from(LONG if not isinstance(items[0], dict | list) else LONG_TABLES))
            new = [copy.deepcopy(items[i % len(items)]) for i in range(n)]
        elif op == "unequal" and isinstance(old, list):
            new = old[: -self.draw(st.integers(1, 3))] if old and self.draw(st.booleans()) else \
                old + [copy.deepcopy(old[-1] if old else 0)] * self.draw(st.integers(1, 3))
        elif op == "nest":
            depth = self.draw(st.sampled_from(DEPTHS))
            if depth > 64:
                arrays = self.draw(st.booleans())
                new = self.raw_token("[" * depth + "]" * depth if arrays
                                     else ("{a=" if self.toml else '{"a":') * depth + "1" + "}" * depth)
            else:
                new = old if old is not None or not self.toml else 0
                for _ in range(depth):
                    new = [new] if self.draw(st.booleans()) else {"a": new}
        elif op == "retype":
            new = retyped(old, self.toml)
        else:
            new = self.value()
        if not path:
            return new
        parent[path[-1]] = new
        return doc


def retyped(value, toml: bool):
    """The same content as another type: 5 -> "5", "x" -> ["x"], [..] -> {"0": ..}, {..} -> [..]."""
    if isinstance(value, bool):
        return int(value)
    if isinstance(value, int | float):
        return str(value)
    if isinstance(value, str):
        return [value]
    if isinstance(value, list):
        return {str(i): v for i, v in enumerate(value)}
    if isinstance(value, dict):
        return list(value.values())
    return 0 if toml else False


def damage_text(data, raw: bytes) -> bytes:
    """Byte damage to a text file, now and then: cut short, invalid UTF-8 or a NUL spliced in, a BOM in front."""
    kind = {13: "truncate", 14: "junk", 15: "bom"}.get(data.draw(st.integers(0, 15), "text damage"))
    if kind == "truncate":
        return raw[: data.draw(st.integers(0, len(raw)))]
    if kind == "junk":
        at = data.draw(st.integers(0, len(raw)))
        return raw[:at] + data.draw(st.sampled_from([b"\xff\xfe", b"\x00", b"\xc3", b"\xed\xa0\x80"])) + raw[at:]
    if kind == "bom":
        return b"\xef\xbb\xbf" + raw
    return raw


# ---------------------------------------------------------------------------------------------- the files
@pytest.fixture(scope="module")
def tree(tmp_path_factory, small_export) -> Path:
    """A copy of the samples and of a small export, with a secret outside it (``../outside/``) and, in the
    export's folder and the scenes' folder, traps: a symlink to the secret, one to /dev/zero, a FIFO."""
    base = tmp_path_factory.mktemp("fuzz")
    outside = base / "outside"
    outside.mkdir()
    root = base / "root"
    for name in ("features", "patterns", "scenes", "sprites", "backgrounds"):
        shutil.copytree(SAMPLES / name, root / name)
    shutil.copytree(small_export, root / "export")
    (outside / "secret.bin").write_bytes((root / "export" / "autumn_street.bin").read_bytes())  # the right size
    shutil.copy(root / "sprites" / "maple_03.png", outside / "secret.png")
    for folder, suffix in ((root / "export", ".bin"), (root / "scenes", ".png")):
        (folder / f"link{suffix}").symlink_to(outside / f"secret{suffix}")
        (folder / f"zero{suffix}").symlink_to("/dev/zero")
        os.mkfifo(folder / f"pipe{suffix}")
    return root


@pytest.fixture(scope="module")
def tiny_scene():
    """The scene the patterns' first use builds: the defaults, 3 leaves for half a second."""
    return scenefile.load_scene(None, leaves=3, duration=0.5)


def write(path: Path, data: bytes) -> Path:
    path.write_bytes(data)
    return path


# ---------------------------------------------------------------------------------------------- features, patterns
def read_features(path: Path) -> dict:
    """As ``leafusd compare`` reads a features file (``leafusd learn`` reads it with jsonio.read alone, and its
    learn() makes the same checks and more)."""
    return check_sequences(jsonio.read(path, "leafusd.features"), path)


def use_features(doc: dict) -> None:
    """What ``learn`` and ``compare`` do next, each on its own: a tiny learn, and compare's table."""
    refused = []
    for step in (lambda: learn.learn(doc, networks=1, neurons=2, steps=2, subset=1),
                 lambda: evaluate.summary(doc, doc)):
        try:
            step()
        except InputError as e:  # learn refuses what it cannot learn from; compare must still not crash on it
            refused.append(e)
    if refused:
        raise refused[0]


@fuzz(150)
@given(data=st.data())
@pytest.mark.slow
def test_the_features_reader_loads_or_refuses_a_mutated_file(tree, data):
    seed = json.loads((tree / "features" / "maple_small.json").read_text())
    m = Mutator(data)
    targets = [("sequences", "*", k) for k in ("frames", "cx", "theta", "l1", "dx", "elongation", "id", "source")]
    targets += [("fps",), ("pixel_size",), ("sequences", "*", "frames", "*"), ("sequences", "*", "theta", "*"),
                ("sequences", "*", "frame_size", "*")]
    text = m.text(m.mutate(seed, targets=targets))
    path = write(tree / "features" / "fuzz.json", damage_text(data, text.encode()))
    read_or_refuse(read_features, path, path.parent, use=use_features)


@fuzz(150)
@given(data=st.data())
@pytest.mark.slow
def test_the_patterns_reader_loads_or_refuses_a_mutated_file(tree, tiny_scene, data):
    seed = json.loads((tree / "patterns" / "maple.json").read_text())
    seed["patterns"] = seed["patterns"][:6]  # still a valid file, read in a third of the time
    m = Mutator(data)
    targets = [("patterns", "*", k) for k in ("theta", "l1", "dx", "neurons", "sigma", "frames_per_neuron",
                                               "direction", "id")]
    targets += [("patterns", "*", "dy", "*"), ("patterns", "*", "l2", "*"), ("fps",), ("frame_size",),
                ("rest_size",), ("rest_size", "*"), ("pixel_size",), ("patterns",)]
    text = m.text(m.mutate(seed, targets=targets))
    path = write(tree / "patterns" / "fuzz.json", damage_text(data, text.encode()))

    # as `leafusd export` reads its INPUT, then the tracks of a tiny scene (`export`, `plot`)
    read_or_refuse(load_input, path, path.parent, use=lambda doc: scene.build_tracks(doc, tiny_scene))


# ---------------------------------------------------------------------------------------------- scenes
#: Paths a scene may name, relative to its folder: its own samples, a symlink to a file outside, traps (a
#: symlink to /dev/zero, a FIFO, a folder), names that the OS refuses (too long, a NUL byte), absolute ones.
SCENE_PATHS = ["zero.png", "pipe.png", "link.png", ".", "..", "", "/dev/zero", "/dev/stdin", "/etc/passwd",
               "../../outside/secret.png", "a" * 300, "x/" * 3000, "x\x00y.png", "../patterns/maple.json",
               "autumn_street.toml", "~/x.png", "%2e%2e/sprites/maple_00.png", "../sprites/maple_00.png",
               "../backgrounds/autumn_forest.png"]


def scene_files(path: Path) -> list[str]:
    """The regular files a scene file names (strings resolved from its folder): a scene may open those."""
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except Exception:  # not TOML: it names nothing
        return []
    found = []

    def walk(node):
        if isinstance(node, dict):
            node = list(node.values())
        if isinstance(node, list):
            for v in node:
                walk(v)
        elif isinstance(node, str):
            try:
                p = (path.parent / node).resolve()
                if p.is_file():
                    found.append(str(p))
            except (OSError, ValueError):
                pass

    walk(doc)
    return found


@fuzz(250)
@given(data=st.data())
@pytest.mark.slow
def test_the_scene_reader_loads_or_refuses_a_mutated_file(tree, data):
    name = data.draw(st.sampled_from(["autumn_street", "cherry_blossom"]), "scene")
    seed = tomllib.loads((tree / "scenes" / f"{name}.toml").read_text())
    m = Mutator(data, toml=True, hostile=st.sampled_from(SCENE_PATHS),
                hostile_keys=("sprite", "sprite_back", "background", "patterns"))
    keys = [(k,) for k in ("seed", "fps", "duration", "leaves", "mode", "slow_motion", "pixel_size", "patterns",
                           "background", "name")]
    keys += [("camera", k) for k in ("height", "fov", "aspect")] + [("layers", k) for k in ("count", "near", "far",
                                                                                          "depths", "coefficients")]
    keys += [("wind", k) for k in ("velocity", "gusts", "gust_velocity", "gust_duration")]
    keys += [("species", "*", k) for k in ("name", "sprite", "sprite_back", "size", "speed", "weight")]
    text = m.text(m.mutate(seed, targets=keys))
    path = write(tree / "scenes" / "fuzz.toml", damage_text(data, text.encode()))
    read_or_refuse(scenefile.load_scene, path, tree, files=scene_files(path))


# ---------------------------------------------------------------------------------------------- glTF
#: URIs a glTF may give a buffer or an image: outside in every spelling, traps inside (a symlink out, one to
#: /dev/zero, a FIFO, a folder), names the OS refuses, other schemes, data: URIs with bad or short base64.
HOSTILE_URIS = ["/etc/passwd", "../../../../etc/passwd", "../../outside/secret.bin", "%2e%2e/%2e%2e/outside/secret.bin",
                "..%2f..%2foutside%2fsecret.bin", "sub/../../../outside/secret.bin", "file:///etc/passwd",
                "file:../../outside/secret.bin", "/dev/zero", "/dev/stdin", "/proc/self/environ",
                "http://example.com/x.bin", "\\\\server\\share\\x.bin", "C:/x.bin", "C:\\x.bin", "link.bin",
                "zero.bin", "pipe.bin", "textures", "textures/", "", ".", "missing.bin", "a" * 300, "x/" * 3000,
                "x\x00y.bin", "%00", "autumn_street.bin", "autumn_street.gltf", "textures/background.png",
                "textures/%2e%2e/%2e%2e/%2e%2e/outside/secret.bin", "autumn_street.bin?x=1",
                "data:application/octet-stream;base64,!!!!", "data:application/octet-stream;base64,AAAA",
                "data:;base64,", "data:", "data:image/png;base64,iVBORw0KGgo=", "data:text/plain,hello",
                "data:application/octet-stream;base64," + "A" * 4001]
#: The fields of a glTF document that the reader follows, as paths ("*": any index of that list).
GLTF_FIELDS = [
    ("buffers", "*", "uri"), ("buffers", "*", "byteLength"), ("images", "*", "uri"), ("images", "*", "bufferView"),
    ("images", "*", "mimeType"), ("bufferViews", "*", "byteOffset"), ("bufferViews", "*", "byteLength"),
    ("bufferViews", "*", "byteStride"), ("bufferViews", "*", "buffer"), ("accessors", "*", "count"),
    ("accessors", "*", "byteOffset"), ("accessors", "*", "componentType"), ("accessors", "*", "type"),
    ("accessors", "*", "bufferView"), ("accessors", "*", "normalized"), ("accessors", "*", "sparse"),
    ("accessors", "*"), ("scenes", 0, "extras", "leafusd", "frames"), ("scenes", 0, "extras", "leafusd", "fps"),
    ("scenes", 0, "extras", "leafusd", "name"), ("scenes", 0, "nodes"), ("scene",), ("nodes", "*", "children"),
    ("nodes", "*", "mesh"), ("nodes", "*", "camera"), ("nodes", "*", "matrix"), ("nodes", "*", "rotation"),
    ("nodes", "*", "scale"), ("nodes", "*", "translation"), ("animations", 0, "samplers", "*", "input"),
    ("animations", 0, "samplers", "*", "output"), ("animations", 0, "samplers", "*", "interpolation"),
    ("animations", 0, "channels", "*", "sampler"), ("animations", 0, "channels", "*", "target", "node"),
    ("animations", 0, "channels", "*", "target", "path"), ("cameras", 0, "type"),
    ("cameras", 0, "perspective", "yfov"), ("cameras", 0, "perspective", "aspectRatio"),
    ("cameras", 0, "perspective", "znear"), ("cameras", 0, "orthographic"), ("materials", "*", "alphaMode"),
    ("materials", "*", "alphaCutoff"), ("materials", "*", "pbrMetallicRoughness", "baseColorFactor"),
    ("materials", "*", "pbrMetallicRoughness", "baseColorTexture", "index"), ("textures", "*", "source"),
    ("meshes", "*", "primitives", 0, "indices"), ("meshes", "*", "primitives", 0, "mode"),
    ("meshes", "*", "primitives", 0, "material"), ("meshes", "*", "primitives", 0, "attributes", "POSITION"),
    ("meshes", "*", "primitives", 0, "attributes", "TEXCOORD_0"), ("asset", "version"),
]
gltf_hostile = (st.sampled_from(HOSTILE_URIS) | st.sampled_from(EDGE_NUMBERS)
                | st.lists(st.sampled_from(EDGE_NUMBERS), min_size=0, max_size=17)
                # a whole accessor: without a bufferView (zeros), claiming any count
                | st.fixed_dictionaries({"componentType": st.sampled_from([5126, 5123, 5125]),
                                         "count": st.sampled_from(EDGE_NUMBERS),
                                         "type": st.sampled_from(["SCALAR", "VEC2", "VEC3", "VEC4", "MAT4"])})
                | st.sampled_from(["MAT3", "VEC9", "STEP", "CUBICSPLINE", "weights", "orthographic", "BLEND"]))


def read_gltf(path: Path):
    """As ``leafusd render`` reads a file: the registry's reader for its suffix."""
    return render.read_scene(path)


@pytest.mark.filterwarnings("ignore::UserWarning:pygltflib")  # its own words on a damaged file
@fuzz(250)
@given(data=st.data())
@pytest.mark.slow
def test_the_gltf_reader_loads_or_refuses_a_mutated_gltf(tree, data):
    folder = tree / "export"
    seed = json.loads((folder / "autumn_street.gltf").read_text())
    m = Mutator(data, hostile=gltf_hostile, hostile_keys=("uri",))
    text = m.text(m.mutate(seed, targets=GLTF_FIELDS))
    path = write(folder / "fuzz.gltf", damage_text(data, text.encode()))
    read_or_refuse(read_gltf, path, folder)


def glb_parts(data: bytes) -> tuple[bytes, bytes]:
    jlen = struct.unpack_from("<I", data, 12)[0]
    blen = struct.unpack_from("<I", data, 20 + jlen)[0]
    return data[20: 20 + jlen], data[28 + jlen: 28 + jlen + blen]


def glb(json_chunk: bytes, bin_chunk: bytes) -> bytes:
    """A GLB container around the two chunks, padded as the spec says (JSON with spaces, BIN with zeros)."""
    json_chunk += b" " * (-len(json_chunk) % 4)
    bin_chunk += b"\0" * (-len(bin_chunk) % 4)
    body = (struct.pack("<I4s", len(json_chunk), b"JSON") + json_chunk
            + struct.pack("<I4s", len(bin_chunk), b"BIN\0") + bin_chunk)
    return struct.pack("<4sII", b"glTF", 2, 12 + len(body)) + body


@pytest.mark.filterwarnings("ignore::UserWarning:pygltflib")  # its own words on a damaged file
@fuzz(150)
@given(data=st.data())
@pytest.mark.slow
def test_the_gltf_reader_loads_or_refuses_a_glb_with_a_mutated_json_chunk(tree, data):
    folder = tree / "export"
    json_chunk, bin_chunk = glb_parts((folder / "autumn_street.glb").read_bytes())
    m = Mutator(data, hostile=gltf_hostile, hostile_keys=("uri",))
    text = m.text(m.mutate(json.loads(json_chunk), targets=GLTF_FIELDS))
    path = write(folder / "fuzz.glb", glb(damage_text(data, text.encode()), bin_chunk))
    read_or_refuse(read_gltf, path, folder)


@pytest.mark.filterwarnings("ignore::UserWarning:pygltflib")  # its own words on a damaged file
@fuzz(200)
@given(data=st.data())
@pytest.mark.slow
def test_the_gltf_reader_loads_or_refuses_a_glb_with_damaged_bytes(tree, data):
    folder = tree / "export"
    blob = bytearray((folder / "autumn_street.glb").read_bytes())
    jlen = struct.unpack_from("<I", blob, 12)[0]
    # where damage lands: the header and chunk headers (lengths, types), the JSON, the BIN (keys, matrices), anywhere
    regions = [(0, 20), (20 + jlen, 28 + jlen), (20, 20 + jlen), (28 + jlen, min(len(blob), 28 + jlen + 4096)),
               (0, len(blob))]
    for _ in range(data.draw(st.integers(1, 4), "damages")):
        lo, hi = data.draw(st.sampled_from(regions), "region")
        hi = max(lo + 1, min(hi, len(blob)))
        at = data.draw(st.integers(lo, hi - 1), "offset") if blob else 0
        op = data.draw(st.sampled_from(["flip", "u32", "truncate", "splice", "insert", "delete"]), "damage")
        if op == "flip" and at < len(blob):
            blob[at] ^= data.draw(st.integers(1, 255))
        elif op == "u32" and at + 4 <= len(blob):
            value = data.draw(st.sampled_from([0, 1, 3, 0xFFFFFFFF, 2**31, len(blob), len(blob) + 4, jlen + 4])
                              | st.integers(0, 2**32 - 1))
            struct.pack_into("<I", blob, at, value)
        elif op == "truncate":
            del blob[at:]
        elif op == "splice":
            src = data.draw(st.integers(0, max(0, len(blob) - 1)))
            blob[at: at + 64] = blob[src: src + 64]
        elif op == "insert":
            blob[at:at] = data.draw(st.binary(min_size=1, max_size=16))
        elif op == "delete":
            del blob[at: at + data.draw(st.integers(1, 64))]
    path = write(folder / "fuzz.glb", bytes(blob))
    read_or_refuse(read_gltf, path, folder)


# ---------------------------------------------------------------------------------------------- the bounds can fail
def test_the_seed_files_load_within_the_bounds(tree, tiny_scene):
    """The properties start from files that load: each seed returns (no InputError) inside the bounds."""
    doc = read_or_refuse(read_features, tree / "features" / "maple_small.json", tree / "features", use=use_features)
    assert len(doc["sequences"]) == 12
    doc = read_or_refuse(load_input, tree / "patterns" / "maple.json", tree / "patterns",
                         use=lambda doc: scene.build_tracks(doc, tiny_scene))
    assert len(doc["patterns"]) == 50
    for name in ("autumn_street", "cherry_blossom"):
        path = tree / "scenes" / f"{name}.toml"
        assert read_or_refuse(scenefile.load_scene, path, tree, files=scene_files(path)).name == name
    for suffix in (".gltf", ".glb"):
        got = read_or_refuse(read_gltf, tree / "export" / f"autumn_street{suffix}", tree / "export")
        assert len(got.cards) == 7 and got.frames == 9


def test_the_watch_catches_a_read_outside_the_folder(tree):
    """The audit hook stops an open outside the folder before it happens, though the reader was told it may."""
    folder = tree / "export"
    doc = json.loads((folder / "autumn_street.gltf").read_text())
    doc["buffers"][0]["uri"] = "../../outside/secret.bin"
    path = write(folder / "out.gltf", json.dumps(doc).encode())
    with pytest.raises(OutsideRead, match=r"outside/secret\.bin"):
        read_or_refuse(lambda p: render.read_scene(p, allow_outside=True), path, folder)
    assert len(render.read_scene(path, allow_outside=True).cards) == 7  # unwatched, the same read succeeds


def test_a_symlink_out_of_the_folder_is_refused_and_not_followed(tree):
    folder = tree / "export"
    for uri, kind in (("link.bin", "buffers"), ("zero.bin", "buffers"), ("link.bin", "images"), ("zero.bin", "images")):
        doc = json.loads((folder / "autumn_street.gltf").read_text())
        doc[kind][0]["uri"] = uri
        path = write(folder / "sym.gltf", json.dumps(doc).encode())
        err = read_or_refuse(read_gltf, path, folder)
        assert isinstance(err, InputError) and f"{uri!r} is refused: it resolves outside" in str(err)


@pytest.mark.slow
def test_the_memory_bound_and_the_hang_guard_can_fail(tree):
    import numpy as np

    features = tree / "features" / "maple_small.json"
    over = (MEMORY + 64 * 2**20) // 8  # float64s: 64 MB past the bound
    gc.collect()  # garbage freed during the read would be reused first: the bound is loose by that much
    assert read_or_refuse(lambda p: np.ones(MEMORY // 16).sum(), features, tree) == MEMORY // 16  # 250 MB: fine
    gc.collect()
    with pytest.raises(MemoryError):
        read_or_refuse(lambda p: np.ones(over), features, tree)

    def hidden(p):  # a reader that turns the MemoryError into an InputError does not hide it
        try:
            np.ones(over)
        except MemoryError:
            raise InputError(f"{p}: cannot read it") from None

    gc.collect()
    with pytest.raises(AssertionError, match="ran out of its 500 MB"):
        read_or_refuse(hidden, features, tree)
    global HANG
    HANG, saved = 0.5, HANG
    try:
        with pytest.raises(Hang):
            read_or_refuse(lambda p: open(p).read(), tree / "export" / "pipe.bin", tree / "export")  # blocks
    finally:
        HANG = saved
