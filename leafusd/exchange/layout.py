"""The exported layout: what every writer of one export shares, worked out once from the scene and its tracks.

An export folder holds ``<name>.<suffix>`` per format and the textures they share under ``textures/``:
``<species>_front.png`` and ``<species>_back.png`` per species (the species' name made safe for a file and a
prim) and ``background.png``. Each writer takes an :class:`ExportLayout`, which holds those names and paths, the
side cards, both quaternion orders, the alpha cut-off and the camera's clip planes, so no writer works them out
again.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..choices import AUTO_POINTINSTANCER, INSTANCING
from ..errors import InputError, check_choice
from ..scene.model import SceneConfig, Tracks, card_geometry

#: The alpha at and above which a leaf's texel is drawn (glTF MASK ``alphaCutoff``, USD ``opacityThreshold``).
ALPHA_CUTOFF = 0.5
#: The exported camera's near and far clip planes, metres.
CLIP_RANGE = (0.1, 1000.0)
TEXTURE_FOLDER = "textures"


def safe_name(text: str) -> str:
    """``text`` with every character but letters, digits, ``_`` and ``-`` replaced by ``_``: a file name stem and a
    USD prim name."""
    return "".join(c if c.isalnum() or c in "_-" else "_" for c in text)


def check_stem(name: str) -> str:
    """An export's name, refused unless it is a plain file name stem."""
    if (not name or name in (".", "..") or any(c in name for c in '/\\:') or name.startswith(".")
            or not name.isprintable()):
        raise InputError(f"name {name!r}: a file name stem, without folders (no /, \\, :, leading . or control "
                         "characters)",
                         parameter="name")
    return name


@dataclass(frozen=True)
class AssetNames:
    """The names an export gives its parts, from the scene alone (so that a run can refuse before any work).

    species : one safe name per species
    textures : (front, back) PNG paths relative to the folder, one pair per species
    background : the plate's PNG path relative to the folder, or None
    """

    name: str
    species: tuple[str, ...]
    textures: tuple[tuple[str, str], ...]
    background: str | None

    @classmethod
    def of(cls, cfg: SceneConfig, name: str | None = None) -> AssetNames:
        stem = check_stem(name or cfg.name)
        species = tuple(safe_name(sp.name) for sp in cfg.species)
        textures = tuple((f"{TEXTURE_FOLDER}/{s}_front.png", f"{TEXTURE_FOLDER}/{s}_back.png") for s in species)
        plate = f"{TEXTURE_FOLDER}/background.png" if cfg.background is not None else None
        return cls(name=stem, species=species, textures=textures, background=plate)

    def texture_files(self) -> list[str]:
        """Every texture path, fronts and backs by species, then the plate."""
        return [f for pair in self.textures for f in pair] + ([self.background] if self.background else [])


def resolve_instancing(instancing: str, leaves: int) -> str:
    """``xform`` or ``pointinstancer`` for an instancing option (``auto`` chooses by the leaf count)."""
    check_choice("instancing", instancing, INSTANCING)
    if instancing == "auto":
        return "pointinstancer" if leaves > AUTO_POINTINSTANCER else "xform"
    return instancing


@dataclass(frozen=True)
class ExportLayout:
    """One export: its tracks, its names and paths, and what the writers derive from them.

    folder : the export folder; texture paths are relative to it (see :meth:`seen_from`)
    background : (plate path, the image's width / height), or None
    instancing : ``xform`` or ``pointinstancer`` (USD's forms; glTF always writes a node per leaf)
    """

    tracks: Tracks
    name: str
    folder: Path
    species: tuple[str, ...]
    textures: tuple[tuple[str, str], ...]
    background: tuple[str, float] | None
    instancing: str = "xform"
    cutoff: float = ALPHA_CUTOFF
    clip: tuple[float, float] = CLIP_RANGE

    @classmethod
    def of(cls, tracks: Tracks, names: AssetNames, *, folder: str | Path, plate_aspect: float | None = None,
           instancing: str = "auto") -> ExportLayout:
        if (names.background is None) != (plate_aspect is None):
            raise ValueError("a plate needs its aspect, and an aspect needs a plate")
        background = (names.background, float(plate_aspect)) if names.background is not None else None
        return cls(tracks=tracks, name=names.name, folder=Path(folder), species=names.species,
                   textures=names.textures, background=background,
                   instancing=resolve_instancing(instancing, len(tracks.ids)))

    def seen_from(self, prefix: str) -> ExportLayout:
        """The same layout with its texture paths as seen from a folder ``prefix`` away (``..`` for a stage
        written one folder down)."""
        textures = tuple((f"{prefix}/{a}", f"{prefix}/{b}") for a, b in self.textures)
        plate = (f"{prefix}/{self.background[0]}", self.background[1]) if self.background else None
        return dataclasses.replace(self, textures=textures, background=plate)

    def part(self, leaves: np.ndarray) -> ExportLayout:
        """The same layout with only the leaves at index ``leaves`` (K,) int: one of the parts a split export
        writes, each a whole scene (camera, plate) with its own animation."""
        t = self.tracks
        per_leaf = {k: getattr(t, k)[leaves] for k in ("species", "layer", "coefficient", "appear", "land",
                                                       "position", "orientation", "scale", "velocity", "swing",
                                                       "visible", "front")}
        tracks = dataclasses.replace(t, ids=[t.ids[i] for i in leaves], patterns=[t.patterns[i] for i in leaves],
                                     world_scale=None if t.world_scale is None else t.world_scale[leaves], **per_leaf)
        return dataclasses.replace(self, tracks=tracks)

    @property
    def orthographic(self) -> bool:
        """The camera is orthographic (flat layers), framing ``tracks.camera["half_height"]`` metres each way."""
        return self.tracks.camera.get("projection") == "orthographic"

    # ------------------------------------------------------------------------------------------ sides
    def side_cards(self, species: int) -> tuple[tuple, tuple]:
        """The front and back card of a species, each ``(points, st, normal)`` of :func:`card_geometry`, back to
        back: the front faces +Z and the back -Z. In every mode the leaf's own rotation turns the side it shows to
        the camera, and back-face culling hides the other (sprite mode's swaps are turns:
        :func:`~leafusd.scene.sprite_turns`)."""
        length, width = self.tracks.card[species]
        return card_geometry(length, width), card_geometry(length, width, facing_back=True)

    # ------------------------------------------------------------------------------------------ rotations
    @property
    def rotation_wxyz(self) -> np.ndarray:
        """Leaf orientations, (w, x, y, z) as USD spells them: (L, F, 4) float64."""
        return self.tracks.orientation

    @property
    def rotation_xyzw(self) -> np.ndarray:
        """Leaf orientations, (x, y, z, w) as glTF and Vt's quaternion arrays lay them out: (L, F, 4) float64."""
        return self.tracks.orientation[..., [1, 2, 3, 0]]
