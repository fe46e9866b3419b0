"""File formats, one module per format and direction, and the one table that names them.

Every format leafusd writes or reads is a :class:`Format` in the registry below. ``export`` writes, ``render``
reads, ``validate`` checks and the CLI offers exactly the formats listed here, so adding one touches its own
module and one :func:`register` line.

The interface a format implements (each part optional; a reference ``"module:name"`` is imported on first use,
so that listing the formats does not load pxr or pygltflib):

``writer(path: Path, layout: ExportLayout) -> None``
    Write the asset at ``path`` (and its side files, named by ``side_files``) from an
    :class:`~leafusd.exchange.layout.ExportLayout`, whole or not at all.
``reader(path: Path, *, allow_outside: bool = False) -> RenderScene``
    The file as a :class:`~leafusd.renderscene.RenderScene`, at the file's own frame rate. Bad input raises
    :class:`~leafusd.errors.InputError` naming the file. A reader opens no file outside the folder of ``path``
    (:mod:`leafusd.files.confine`) unless ``allow_outside``.
``validator(paths: list[Path]) -> list[Report]``
    One :class:`Report` per path, in order: the format's own validator (``check`` names it in the report).
``outside(path: Path) -> list[str]``
    Every reference of the file to a file outside its folder (or to no file: an absolute path, a URI scheme),
    read without following them: what makes an export folder not self-contained.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from ..errors import InputError

if TYPE_CHECKING:  # the registry itself loads neither the layout's scene nor the renderer's model
    from ..renderscene import RenderScene
    from .layout import ExportLayout


@dataclass
class Report:
    """What a format's validator says about one file. ``status`` is ``pass``, ``fail`` or ``skip``."""

    status: str
    detail: str = ""
    messages: list[str] = field(default_factory=list)


Ref = Callable[..., Any] | str


@dataclass(frozen=True)
class Format:
    """One file format.

    name : what ``--format`` calls it
    suffixes : lower case with the dot; an asset is written with the first
    side_files : suffixes of files written beside the asset with its stem (a .gltf's ``.bin``)
    check : the name of the validator's check in ``leafusd validate``
    reference : the format ``validate`` compares the other formats' renders with (one format says so)
    """

    name: str
    suffixes: tuple[str, ...]
    description: str
    writer: Ref | None = None
    reader: Ref | None = None
    validator: Ref | None = None
    check: str | None = None
    outside: Ref | None = None
    reference: bool = False
    side_files: tuple[str, ...] = ()

    def files(self, stem: str) -> list[str]:
        """The file names an export of this format named ``stem`` writes."""
        return [stem + self.suffixes[0]] + [stem + s for s in self.side_files]

    def write(self, path: str | Path, layout: ExportLayout) -> None:
        """Write ``layout`` as ``path`` with this format's writer."""
        if self.writer is None:
            raise InputError(f"{path}: leafusd reads {self.name} files but does not write them")
        _resolve(self.writer)(Path(path), layout)

    def read(self, path: str | Path, *, allow_outside: bool = False) -> RenderScene:
        """Read ``path`` with this format's reader, confined to its folder unless ``allow_outside``."""
        if self.reader is None:
            raise InputError(f"{path}: leafusd writes {self.name} files but cannot read them back")
        return _resolve(self.reader)(Path(path), allow_outside=allow_outside)

    def references_outside(self, path: str | Path) -> list[str]:
        """What ``path`` names outside its folder (empty for a format that names no other file)."""
        return [] if self.outside is None else _resolve(self.outside)(Path(path))

    def validate(self, paths: list[Path]) -> list[Report]:
        """This format's validator on ``paths``: one report each."""
        if self.validator is None:
            return [Report("skip", f"{self.name} has no validator") for _ in paths]
        return _resolve(self.validator)(list(paths))


def _resolve(ref: Ref) -> Callable[..., Any]:
    if callable(ref):
        return ref
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)


_REGISTRY: dict[str, Format] = {}


def __getattr__(name: str) -> Any:
    """``from leafusd.exchange import jsonio``, as the Python API was documented before, gives
    :mod:`leafusd.files.jsonio` (its home since file I/O left the formats package); loaded on use, as before."""
    if name == "jsonio":
        from ..files import jsonio

        return jsonio
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def register(fmt: Format, *, replace: bool = False) -> Format:
    """Add a format to the table (in order: exports write formats in the order they were registered)."""
    if not fmt.suffixes or any(s != s.lower() or not s.startswith(".") for s in fmt.suffixes):
        raise ValueError(f"format {fmt.name!r}: suffixes must be lower case and start with a dot")
    if fmt.name in _REGISTRY and not replace:
        raise ValueError(f"format {fmt.name!r} is registered already")
    taken = {s: f.name for f in _REGISTRY.values() if f.name != fmt.name for s in f.suffixes}
    if clash := [s for s in fmt.suffixes if s in taken]:
        raise ValueError(f"format {fmt.name!r}: {clash[0]} belongs to {taken[clash[0]]!r}")
    _REGISTRY[fmt.name] = fmt
    return fmt


def unregister(name: str) -> None:
    """Take a format out of the table (a test's toy format, say); unknown names are ignored."""
    _REGISTRY.pop(name, None)


def formats() -> list[Format]:
    """Every registered format, in registration order."""
    return list(_REGISTRY.values())


def writable() -> list[str]:
    """The names of the formats leafusd writes, in the order an export writes them."""
    return [f.name for f in _REGISTRY.values() if f.writer is not None]


def get(name: str, *, writing: bool = True) -> Format:
    """The format called ``name`` (case and a leading dot ignored); with ``writing``, only one leafusd writes."""
    key = name.strip().lower().lstrip(".")
    usable = [f.name for f in _REGISTRY.values() if f.writer is not None or not writing]
    if key not in usable:
        raise InputError(f"format must be one of {', '.join(sorted(usable))}; got {name!r}", parameter="format")
    return _REGISTRY[key]


def for_path(path: str | Path, *, reading: bool = True) -> Format:
    """The format of a file, by its suffix; refused when no format (that reads, with ``reading``) takes it."""
    suffix = Path(path).suffix.lower()
    usable = [f for f in _REGISTRY.values() if (f.reader if reading else f.writer) is not None]
    for f in usable:
        if suffix in f.suffixes:
            return f
    want = ", ".join(s for f in usable for s in f.suffixes)
    raise InputError(f"{path}: not a file leafusd {'reads' if reading else 'writes'} (want {want})")


def reference_suffix() -> str:
    """The suffix of the format whose renders ``validate`` holds the others to."""
    return next(f.suffixes[0] for f in _REGISTRY.values() if f.reference)


def asset_suffixes() -> tuple[str, ...]:
    """The suffixes of the assets an export writes (what ``validate`` looks for in a folder)."""
    return tuple(f.suffixes[0] for f in _REGISTRY.values() if f.writer is not None)


_USD_READ = "leafusd.exchange.usd_read:read_render_scene"
_USD_CHECK = "leafusd.exchange.usd_validate:reports"
_USD_OUTSIDE = "leafusd.exchange.usd_read:outside_references"
_GLTF_OUTSIDE = "leafusd.exchange.gltf_read:outside_references"
_GLTF_READ = "leafusd.exchange.gltf_read:read_render_scene"
_GLTF_CHECK = "leafusd.exchange.gltf_validate:reports"

register(Format("usda", (".usda",), "USD text", writer="leafusd.exchange.usd_write:write_stage", reader=_USD_READ,
                validator=_USD_CHECK, check="usd-validation", outside=_USD_OUTSIDE))
register(Format("usdc", (".usdc",), "USD crate (binary)", writer="leafusd.exchange.usd_write:write_stage",
                reader=_USD_READ, validator=_USD_CHECK, check="usd-validation", outside=_USD_OUTSIDE, reference=True))
register(Format("usdz", (".usdz",), "USD package for ARKit (a .usdc and its textures)",
                writer="leafusd.exchange.usd_write:write_usdz_asset", reader=_USD_READ, validator=_USD_CHECK,
                check="usd-validation"))
register(Format("glb", (".glb",), "glTF binary, textures embedded", writer="leafusd.exchange.gltf_write:write_gltf",
                reader=_GLTF_READ, validator=_GLTF_CHECK, check="gltf-validator", outside=_GLTF_OUTSIDE))
register(Format("gltf", (".gltf",), "glTF JSON with <name>.bin and the textures beside it",
                writer="leafusd.exchange.gltf_write:write_gltf", reader=_GLTF_READ, validator=_GLTF_CHECK,
                check="gltf-validator", outside=_GLTF_OUTSIDE, side_files=(".bin",)))
register(Format("usd", (".usd",), "USD of either encoding (read only)", reader=_USD_READ, outside=_USD_OUTSIDE))
