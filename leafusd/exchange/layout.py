"""The exported layout: what every writer of one export shares, worked out once from the scene and its tracks.

An export folder holds ``<name>.<suffix>`` per format and the textures they share under ``textures/``:
``<species>_front.png`` and ``<species>_back.png`` per species (the species' name made safe for a file and a
prim) and ``background.png``. Each writer takes an :class:`ExportLayout`, which holds those names and paths, the
side masks, both quaternion orders, the alpha cut-off and the camera's clip planes, so no writer works them out
again.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..choices import AUTO_POINTINSTANCER, INSTANCING
from ..errors import InputError, check_choice
from ..scene import SceneConfig, Tracks, card_geometry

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

    @property
    def orthographic(self) -> bool:
        """The camera is orthographic (flat layers), framing ``tracks.camera["half_height"]`` metres each way."""
        return self.tracks.camera.get("projection") == "orthographic"

    # ------------------------------------------------------------------------------------------ sides
    @property
    def sides_face_camera(self) -> bool:
        """Sprite mode: both side cards face the camera and the shown one swaps. Otherwise (tilt) they are back to
        back, and the card turns over."""
        return self.tracks.mode == "sprite"

    @property
    def side_shown(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Where each side is the one shown, apart from the leaf's own visibility: (front, back), each (L, F) bool;
        None when both sides always are (tilt)."""
        if not self.sides_face_camera:
            return None
        return self.tracks.front, ~self.tracks.front

    @property
    def side_index(self) -> np.ndarray:
        """The side shown, 0 front and 1 back (tilt: always 0, one card with both sides): (L, F) int64."""
        if not self.sides_face_camera:
            return np.zeros(self.tracks.front.shape, dtype=np.int64)
        return np.where(self.tracks.front, 0, 1)

    def side_cards(self, species: int) -> tuple[tuple, tuple]:
        """The front and back card of a species, each ``(points, st, normal)`` of :func:`card_geometry`: in sprite
        mode both face the camera (+Z); otherwise the back is turned to face -Z, back to back with the front."""
        length, width = self.tracks.card[species]
        return (card_geometry(length, width),
                card_geometry(length, width, facing_back=not self.sides_face_camera))

    def side_masks(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per leaf, where its front and back cards show, the leaf's visibility included: (F,) bool each."""
        visible = self.tracks.visible
        shown = self.side_shown
        if shown is None:
            return [(v, v) for v in visible]
        return list(zip(visible & shown[0], visible & shown[1], strict=True))

    # ------------------------------------------------------------------------------------------ rotations
    @property
    def rotation_wxyz(self) -> np.ndarray:
        """Leaf orientations, (w, x, y, z) as USD spells them: (L, F, 4) float64."""
        return self.tracks.orientation

    @property
    def rotation_xyzw(self) -> np.ndarray:
        """Leaf orientations, (x, y, z, w) as glTF and Vt's quaternion arrays lay them out: (L, F, 4) float64."""
        return self.tracks.orientation[..., [1, 2, 3, 0]]
