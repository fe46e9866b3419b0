"""Scene files (TOML), validated against schemas/scene.schema.json, resolved into a SceneConfig."""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import fields
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import InputError, check_seed
from ..files.image import read_rgba
from ..files.kind import check_input, special_kind
from ..files.schema import first_error
from ..memory import Need, refuse_over_limit
from ..scene.model import LayerSpacing, SceneConfig, Species
from ..sprites import aspect

if TYPE_CHECKING:
    import jsonschema

PACKAGED_SPRITES = Path(__file__).resolve().parent.parent / "data" / "sprites"
#: The species of a scene that names none (SceneConfig has none: a species needs its sprite read).
DEFAULT_SPECIES = [{"name": "maple", "sprite": str(PACKAGED_SPRITES / "leaf_03.png")}]

#: Scene-file keys (a top-level key, or a table and its key) and the SceneConfig field each sets. A key the file
#: leaves out keeps the field's default; ``[layers]`` and ``[[species]]`` are read into LayerSpacing and Species.
KEYS: dict[tuple[str, ...], str] = {
    ("seed",): "seed", ("fps",): "fps", ("duration",): "duration", ("leaves",): "leaves", ("mode",): "mode",
    ("slow_motion",): "slow_motion", ("pixel_size",): "pixel_size",
    ("camera", "height"): "camera_height", ("camera", "fov"): "fov", ("camera", "aspect"): "aspect",
    ("ground", "height"): "ground", ("ground", "landing"): "landing",
    ("appear", "at_start"): "at_start", ("appear", "window"): "appear_window",
    ("wind", "velocity"): "wind", ("wind", "gusts"): "gusts", ("wind", "gust_velocity"): "gust_velocity",
    ("wind", "gust_duration"): "gust_duration", ("layers", "mode"): "layer_mode",
}
#: What Python's TOML parser holds a byte of the text at its peak, at the worst measured (a file of short ``[tN]``
#: tables takes 94 B a byte; numbers 2-5): a scene file of more than 16 MiB is refused by its size before it is read.
TOML_BYTES_PER_BYTE = 128
#: The Species fields a ``[[species]]`` entry may set besides its name and sprites.
SPECIES_KEYS = ("size", "speed", "weight")


def _numbers(doc, key: str = ""):
    """Every number of a scene document with its key (``wind.velocity[0]``)."""
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from _numbers(v, f"{key}.{k}" if key else str(k))
    elif isinstance(doc, list):
        for n, v in enumerate(doc):
            yield from _numbers(v, f"{key}[{n}]")
    elif isinstance(doc, float | int) and not isinstance(doc, bool):
        yield key, doc


def _where(err: jsonschema.ValidationError) -> str:
    parts = []
    for p in err.absolute_path:
        parts.append(f"[{p}]" if isinstance(p, int) else (("." if parts else "") + str(p)))
    return "".join(parts) or "(top level)"


def validate_scene(doc: dict, source: str) -> None:
    """Raise InputError naming the key for the first problem of a scene document."""
    err = first_error(doc, "scene.schema.json")
    if err is None:
        return
    if err.validator == "additionalProperties":
        extra = sorted(set(err.instance) - set(err.schema.get("properties", {})))
        where = _where(err)
        key = f"{where}.{extra[0]}" if where != "(top level)" else extra[0]
        valid = ", ".join(sorted(err.schema.get("properties", {})))
        raise InputError(f"{source}: unknown key {key!r} (valid keys here: {valid})")
    if err.validator == "maxItems":  # jsonschema's message quotes the whole array
        raise InputError(f"{source}: {_where(err)}: {len(err.instance):,} entries; a scene has at most "
                         f"{err.validator_value}")
    raise InputError(f"{source}: {_where(err)}: {err.message}")


def _check_overrides(overrides: dict) -> None:
    """The command line's overrides against their keys' ranges in the schema, each named as the option it is
    (``parameter``), not as the scene file: ``fps: 1e+308 is greater than the maximum of 1000``."""
    given = {k: v for k, v in overrides.items() if v is not None}
    if "seed" in given:
        check_seed(given["seed"])
    for key, value in given.items():  # JSON Schema's ranges let nan through
        if isinstance(value, float) and not math.isfinite(value):
            raise InputError(f"{key}: {value} is not a finite number", parameter=key)
    probe = {k: {"count": v} if k == "layers" else v for k, v in given.items()}
    err = first_error(probe, "scene.schema.json")
    if err is not None and err.absolute_path:
        key = str(err.absolute_path[0])
        raise InputError(f"{key}: {err.message}", parameter=key)


def _refuse_over_reading(path: Path) -> None:
    """Refuse, by its size and before it is read, a scene file whose parse would pass the memory limit."""
    if path.is_file():  # a missing file or a folder is the reader's to name
        size = path.stat().st_size
        what = f"{path}: reading its {size:,} bytes of TOML"
        refuse_over_limit([Need(what, TOML_BYTES_PER_BYTE * size)], what=what,
                          remedy=("the file is larger than leafusd reads as a scene", None))


def load_scene(path: str | os.PathLike | None = None, **overrides) -> SceneConfig:
    """Read a scene file (or none: all defaults) and apply CLI overrides (leaves, layers, fps, duration, seed).

    Raises
    ------
    InputError
        The file is missing or not TOML, a key is unknown or of the wrong type, a sprite is missing or not an
        image; the message names the key.
    """
    doc: dict = {}
    base = Path.cwd()
    source = "scene"
    if path is not None:
        p = Path(path)
        source = str(p)
        try:
            _refuse_over_reading(check_input(p))
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError(f"{p}: no such scene file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise InputError(f"{p}: not a valid TOML file ({e})") from None
        except RecursionError:  # tomllib's parser recurses into each nested array and inline table
            raise InputError(f"{p}: its TOML nests arrays or tables too deeply to read") from None
        except ValueError as e:  # tomllib's int() of a number over Python's 4300-digit limit
            raise InputError(f"{p}: not a valid TOML file ({str(e).split(';')[0]})") from None
        base = p.resolve().parent
    validate_scene(doc, source)
    _check_overrides(overrides)
    for key, value in overrides.items():
        if value is None:
            continue
        if key == "layers":
            doc.setdefault("layers", {})["count"] = value
            doc["layers"].pop("depths", None)
        else:
            doc[key] = value
    where = source + " (with the command-line overrides)" if any(v is not None for v in overrides.values()) else source
    for key, value in _numbers(doc):  # TOML has nan and inf, and JSON Schema's "number" lets them through
        if not math.isfinite(value):
            raise InputError(f"{where}: {key}: {value} is not a finite number")
    validate_scene(doc, source + " (with the command-line overrides)" if overrides else source)

    given: dict = {}  # SceneConfig fields the file sets; the others keep the dataclass's defaults
    if "name" in doc or path is not None:
        given["name"] = (doc["name"] if "name" in doc else Path(path).stem).replace(" ", "_")
    for keys, name in KEYS.items():
        table = doc if len(keys) == 1 else doc.get(keys[0], {})
        if keys[-1] in table:
            value = table[keys[-1]]
            given[name] = tuple(value) if isinstance(value, list) else value  # [x, y] pairs are tuples
    layers = doc.get("layers", {})
    if "depths" in layers:
        given["depths"] = [float(d) for d in layers["depths"]]
        if any(b <= a for a, b in zip(given["depths"], given["depths"][1:], strict=False)):
            raise InputError(f"{source}: layers.depths must increase, nearest first")
    else:
        spacing = LayerSpacing(**{f.name: layers[f.name] for f in fields(LayerSpacing) if f.name in layers})
        if spacing.far < spacing.near:
            raise InputError(f"{source}: layers.far ({spacing.far}) is nearer than layers.near ({spacing.near})")
        given["depths"] = spacing.depths()
    if "coefficients" in layers:
        if len(layers["coefficients"]) != len(given["depths"]):
            raise InputError(f"{source}: layers.coefficients has {len(layers['coefficients'])} values for "
                             f"{len(given['depths'])} layers")
        given["coefficients"] = [float(v) for v in layers["coefficients"]]
    if "background" in doc:
        given["background"] = _existing(base, doc["background"], "background", source)
    if "patterns" in doc:
        given["patterns_file"] = base / doc["patterns"]
    given["species"] = [_species(base, sp, i, source) for i, sp in enumerate(doc.get("species") or DEFAULT_SPECIES)]
    cfg = SceneConfig(**given)
    if not cfg.ground < cfg.camera_height:  # the shot looks at leaves falling onto the ground, from above it
        raise InputError(f"{source}: ground.height: {cfg.ground:g} m is not below camera.height "
                         f"({cfg.camera_height:g} m); the ground must be below the camera")
    names = [sp.name for sp in cfg.species]
    if len(set(names)) != len(names):
        raise InputError(f"{source}: species names must differ; got {names}")
    return cfg


def _species(base: Path, sp: dict, i: int, source: str) -> Species:
    """One ``[[species]]`` entry, its sprites checked and its card's aspect read from the front sprite."""
    front = _existing(base, sp["sprite"], f"species[{i}].sprite", source)
    back = _existing(base, sp["sprite_back"], f"species[{i}].sprite_back", source) if "sprite_back" in sp else None
    try:
        rgba = read_rgba(front)
        if back is not None and read_rgba(back).shape[:2] != rgba.shape[:2]:
            raise InputError(f"{back}: the back sprite's size differs from the front's")
    except InputError as e:
        raise InputError(f"{source}: species[{i}]: {e}") from None
    if rgba[..., 3].max() == 0:
        raise InputError(f"{source}: species[{i}].sprite: {front.name} is fully transparent")
    options = {key: sp[key] for key in SPECIES_KEYS if key in sp}  # the others keep Species' defaults
    return Species(name=sp["name"], sprite=front, sprite_back=back, aspect=aspect(rgba), **options)


def _existing(base: Path, value: str, key: str, source: str) -> Path:
    """The regular file ``value`` names (relative to ``base``); refused naming ``key`` when there is none, when it
    is a device, FIFO or folder, or when the OS refuses the name itself (too long, a NUL byte)."""
    shown = repr(value) if len(value) <= 80 else f"{value[:40]!r}... ({len(value)} characters)"
    try:
        p = (base / value).resolve()
        kind = "file" if p.is_file() else "other" if p.exists() else None
    except (OSError, ValueError) as e:  # ENAMETOOLONG, a NUL byte: no file can have that name
        raise InputError(f"{source}: {key}: {shown} is not a usable file name ({getattr(e, 'strerror', None) or e})"
                         ) from None
    if kind is None:
        raise InputError(f"{source}: {key}: no such file {shown} (looked in {base})")
    if kind == "other":
        raise InputError(f"{source}: {key}: {shown} is {special_kind(p) or 'a folder'}, not a file")
    return p
