"""Scene files (TOML), validated against schemas/scene.schema.json, resolved into a SceneConfig."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import jsonschema
import numpy as np

from ..errors import InputError
from ..scene import SceneConfig, Species
from ..sprites import aspect
from .image import read_rgba
from .jsonio import load_schema

PACKAGED_SPRITES = Path(__file__).resolve().parent.parent / "data" / "sprites"


def _where(err: jsonschema.ValidationError) -> str:
    parts = []
    for p in err.absolute_path:
        parts.append(f"[{p}]" if isinstance(p, int) else (("." if parts else "") + str(p)))
    return "".join(parts) or "(top level)"


def validate_scene(doc: dict, source: str) -> None:
    """Raise InputError naming the key for the first problem of a scene document."""
    validator = jsonschema.Draft202012Validator(load_schema("scene.schema.json"))
    err = jsonschema.exceptions.best_match(validator.iter_errors(doc))
    if err is None:
        return
    if err.validator == "additionalProperties":
        extra = sorted(set(err.instance) - set(err.schema.get("properties", {})))
        where = _where(err)
        key = f"{where}.{extra[0]}" if where != "(top level)" else extra[0]
        valid = ", ".join(sorted(err.schema.get("properties", {})))
        raise InputError(f"{source}: unknown key {key!r} (valid keys here: {valid})")
    raise InputError(f"{source}: {_where(err)}: {err.message}")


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
            doc = tomllib.loads(p.read_text(encoding="utf-8"))
        except FileNotFoundError:
            raise InputError(f"{p}: no such scene file") from None
        except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
            raise InputError(f"{p}: not a valid TOML file ({e})") from None
        base = p.resolve().parent
    validate_scene(doc, source)
    for key, value in overrides.items():
        if value is None:
            continue
        if key == "layers":
            doc.setdefault("layers", {})["count"] = value
            doc["layers"].pop("depths", None)
        else:
            doc[key] = value
    validate_scene(doc, source + " (with the command-line overrides)" if overrides else source)

    cfg = SceneConfig()
    cfg.name = doc.get("name", Path(path).stem if path else "leaffall").replace(" ", "_")
    for key in ("seed", "fps", "duration", "leaves", "mode", "slow_motion", "pixel_size"):
        if key in doc:
            setattr(cfg, key, doc[key])
    cam = doc.get("camera", {})
    cfg.camera_height = cam.get("height", cfg.camera_height)
    cfg.fov = cam.get("fov", cfg.fov)
    cfg.aspect = cam.get("aspect", cfg.aspect)
    ground = doc.get("ground", {})
    cfg.ground = ground.get("height", cfg.ground)
    cfg.landing = ground.get("landing", cfg.landing)
    layers = doc.get("layers", {})
    if "depths" in layers:
        cfg.depths = [float(d) for d in layers["depths"]]
        if any(b <= a for a, b in zip(cfg.depths, cfg.depths[1:], strict=False)):
            raise InputError(f"{source}: layers.depths must increase, nearest first")
    else:
        count = layers.get("count", 5)
        near, far = layers.get("near", 4.0), layers.get("far", 9.0)
        if far < near:
            raise InputError(f"{source}: layers.far ({far}) is nearer than layers.near ({near})")
        cfg.depths = list(np.linspace(near, far, count)) if count > 1 else [near]
    if "coefficients" in layers:
        if len(layers["coefficients"]) != len(cfg.depths):
            raise InputError(f"{source}: layers.coefficients has {len(layers['coefficients'])} values for "
                             f"{len(cfg.depths)} layers")
        cfg.coefficients = [float(v) for v in layers["coefficients"]]
    appear = doc.get("appear", {})
    cfg.at_start = appear.get("at_start", cfg.at_start)
    cfg.appear_window = appear.get("window", cfg.appear_window)
    wind = doc.get("wind", {})
    cfg.wind = tuple(wind.get("velocity", cfg.wind))
    cfg.gusts = wind.get("gusts", cfg.gusts)
    cfg.gust_velocity = tuple(wind.get("gust_velocity", cfg.gust_velocity))
    cfg.gust_duration = wind.get("gust_duration", cfg.gust_duration)
    if "background" in doc:
        cfg.background = _existing(base, doc["background"], "background", source)
    if "patterns" in doc:
        cfg.patterns_file = base / doc["patterns"]
    specs = doc.get("species") or [{"name": "maple", "sprite": str(PACKAGED_SPRITES / "leaf_03.png")}]
    for i, sp in enumerate(specs):
        front = _existing(base, sp["sprite"], f"species[{i}].sprite", source)
        back = _existing(base, sp["sprite_back"], f"species[{i}].sprite_back", source) if "sprite_back" in sp \
            else None
        try:
            rgba = read_rgba(front)
            if back is not None and read_rgba(back).shape[:2] != rgba.shape[:2]:
                raise InputError(f"{back}: the back sprite's size differs from the front's")
        except InputError as e:
            raise InputError(f"{source}: species[{i}]: {e}") from None
        if rgba[..., 3].max() == 0:
            raise InputError(f"{source}: species[{i}].sprite: {front.name} is fully transparent")
        cfg.species.append(Species(name=sp["name"], sprite=front, sprite_back=back, size=sp.get("size", 1.0),
                                   speed=sp.get("speed", 1.0), weight=sp.get("weight", 1.0), aspect=aspect(rgba)))
    names = [sp.name for sp in cfg.species]
    if len(set(names)) != len(names):
        raise InputError(f"{source}: species names must differ; got {names}")
    return cfg


def _existing(base: Path, value: str, key: str, source: str) -> Path:
    p = (base / value).resolve()
    if not p.is_file():
        raise InputError(f"{source}: {key}: no such file {value!r} (looked in {base})")
    return p
