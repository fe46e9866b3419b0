"""Validating USD stages with usd-core's UsdValidation framework, for ``leafusd validate``."""

from __future__ import annotations

import os
from pathlib import Path

try:
    from pxr import Sdf, Usd, UsdValidation
except ImportError:  # pragma: no cover - usd-core is a dependency
    raise ImportError("USD validation needs usd-core: pip install usd-core") from None

from ..errors import InputError
from . import Report
from .usd_diagnostics import quiet
from .usd_read import open_stage


@quiet
def validate(path: str | os.PathLike, *, usdz: bool | None = None) -> list[str]:
    """Run every UsdValidation validator that loads; return the errors (warnings are not errors).

    A .usdz also gets the package validators (keyword ``UsdzValidators``: root layer, file types, encapsulation),
    the checks ARKit's packaging rules make. Each finding is ``"<validator>: <message> (<site>)"``.
    """
    usdz = str(path).lower().endswith(".usdz") if usdz is None else usdz
    registry = UsdValidation.ValidationRegistry()
    names = [m.name for m in registry.GetAllValidatorMetadata()
             if usdz or "UsdzValidators" not in list(m.GetKeywords())]
    validators = registry.GetOrLoadValidatorsByName(names)
    try:  # only a stage proven self-contained is composed: validate reads nothing outside the export
        stage = open_stage(path, allow_outside=False)
    except InputError as e:
        return [str(e)]
    errors = UsdValidation.ValidationContext(list(validators)).Validate(stage)
    found = [f"{path}: USD cannot resolve the asset {a!r}" for a in _unresolved_assets(stage)]
    for e in errors:
        if e.GetType() == UsdValidation.ValidationErrorType.Error:
            sites = "; ".join(str(s.GetPrim().GetPath()) if s.IsPrim() else str(s.GetLayer().identifier)
                              for s in e.GetSites()) if e.GetSites() else ""
            validator = e.GetValidator()
            vname = validator.GetMetadata().name if validator else e.GetName()
            found.append(f"{vname}: {e.GetMessage()}" + (f" ({sites})" if sites else ""))
    return found


def validator_count(*, usdz: bool) -> int:
    registry = UsdValidation.ValidationRegistry()
    return sum(1 for m in registry.GetAllValidatorMetadata() if usdz or "UsdzValidators" not in list(m.GetKeywords()))


def _unresolved_assets(stage: Usd.Stage) -> list[str]:
    """Texture (asset-valued) inputs whose file USD's resolver cannot find."""
    missing = []
    for prim in stage.Traverse():
        for attr in prim.GetAttributes():
            if attr.GetTypeName() == Sdf.ValueTypeNames.Asset:
                value = attr.Get()
                if value and value.path and not value.resolvedPath:
                    missing.append(value.path)
    return missing


def reports(paths: list[Path]) -> list[Report]:
    """The registry's validator interface: one :class:`~leafusd.exchange.Report` per stage."""
    out = []
    for path in paths:
        errors = validate(path)
        count = validator_count(usdz=Path(path).suffix.lower() == ".usdz")
        out.append(Report("fail" if errors else "pass", f"{len(errors)} errors from {count} validators", errors))
    return out
