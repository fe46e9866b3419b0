"""Where leafusd's own files are: ``schemas/`` and ``samples/`` sit beside the package in a source checkout and
inside it (as ``leafusd.schemas`` and ``leafusd.samples``) in an installed wheel."""

from __future__ import annotations

import importlib.util
from pathlib import Path


def resource_dir(name: str) -> Path:
    """The folder ``name`` ("schemas" or "samples")."""
    beside = Path(__file__).resolve().parent.parent / name
    if beside.is_dir():
        return beside
    spec = importlib.util.find_spec(f"leafusd.{name}")  # a data-only (namespace) package in the wheel
    if spec is None or not spec.submodule_search_locations:
        raise FileNotFoundError(f"leafusd's {name}/ is neither beside the package nor inside it")
    return Path(next(iter(spec.submodule_search_locations)))
