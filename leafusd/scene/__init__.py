"""Scene synthesis: from generated patterns to many falling leaves (the paper's sections 4 and 5).

Arrays in, arrays out: :func:`build_tracks` turns a patterns document and a :class:`SceneConfig` into per-leaf
animation tracks in world units over the output frame rate. Both exporters and the compositor consume them.

World and camera
----------------
The world is Y-up, in metres. The camera stands at ``(0, camera.height, 0)`` and looks along -Z with a vertical
field of view ``camera.fov``. Layer ``k`` lies at depth ``d_k`` in front of it (``z = -d_k``); its part of the frame
spans ``camera.height ± d_k·tan(fov/2)`` vertically and ``aspect`` times that horizontally.

Units and time
--------------
Pattern values are capture pixels per capture frame. ``pixel_size`` (metres per capture pixel) turns pixels into
metres; the capture fps turns frames into seconds. Image y grows downwards, world Y upwards. Output frame ``f`` is
at time ``f / fps``; one second of capture is ``slow_motion`` seconds of animation. A pattern plays at its own
pace (``frames_per_neuron``): it is first resampled from neurons to capture frames.

Layers
------
Each leaf lies on one layer ``k`` at depth ``d_k``, with the paper's screen-space coefficient ``c_k`` (by default
``c_k = d_0 / d_k``): a leaf on layer ``k`` looks ``c_k`` times as large and moves ``c_k`` times as fast on screen
as one on layer 0. ``layers.mode`` says how the world gives that picture (``LAYER_MODES``):

- ``perspective`` (the default): the world stays physical. A species has one card size at every depth, and the
  pattern motion and the wind have one world speed at every depth; the perspective camera alone makes a far leaf
  ``d_0 / d_k`` as large and as fast on screen.
- ``flat``: the paper's own 2.5-D picture, for orthographic cameras and 2-D engines. Every layer's plane stands at
  ``d_0``, layer ``k`` ``FLAT_LAYER_GAP`` behind layer ``k - 1`` (so every viewer draws the layers far to near),
  and its cards, motion and wind are scaled by ``c_k`` in the world. The camera is orthographic, framing what the
  perspective camera frames at ``d_0``, so depth changes no size.

A species' ``speed`` multiplies the motion in both modes, and its ``size`` the card.

Long falls
----------
Patterns are chained. At each join the next pattern is drawn among the ``CANDIDATES`` that have a run of ``w``
frames, early in them, nearest (normalised feature space) to the current pattern's last ``w`` frames; it is entered
there, and the ``w`` frames are cross-faded (smoothstep weights), so velocity and angle change no faster than
between consecutive frames of the samples. A leaf lands on
the ground plane and rests there still, or is removed, as ``ground.landing`` says.

Sides
-----
In ``sprite`` mode the card is rotated by theta about the view axis and resized by ``l1 / rest_l1`` and
``l2 / rest_l2``; its front and back swap wherever the sign of its own horizontal motion (the swing, without wind)
changes between output frames, as in the paper. The swap is a turn of the card about its long axis
(:func:`sprite_turns`), so one transform carries it and engines show the side by back-face culling: the turn
crosses edge-on halfway between the frames, and at every output frame the side facing the camera is the paper's.
In ``tilt`` mode the card is not squashed across: it tilts about its principal axis by ``arccos(l2 / rest_l2)``,
past 90° while its back is shown, so it turns over physically; the turn is spread over ``FLIP_FRAMES`` output
frames so the angle never jumps.

Wind
----
A constant wind plus raised-cosine gusts is added to the motion linearly (scaled by ``c_k`` in flat mode).

The package
-----------
Three modules, each a job: :mod:`.model` (the config, the tracks and the card, which the writers and the scene
file's reader import alone), :mod:`.chains` (the pattern set, the join search, chaining and sampling) and
:mod:`.build` (:func:`build_tracks` and its steps). Every public name of the three is importable from here, and each
module loads on the first use of one of its names (as scikit-image loads its subpackages), so that
``import leafusd.scene.model`` loads neither the join search nor the features.
"""

from __future__ import annotations

import importlib

#: The module of this package that holds each public name.
_HOME = {name: module for module, names in (
    ("model", ("Species", "LayerSpacing", "SceneConfig", "Tracks", "card_points", "card_geometry")),
    ("chains", ("CANDIDATES", "BLEND", "JOIN_SEARCH_BYTES", "PatternSet", "prepare_patterns", "chain",
                "sample_chains", "Chains", "draw_chains", "play_chains", "played_patterns")),
    ("build", ("FLIP_FRAMES", "SPRITE_TURN_FRAMES", "BYTES_PER_LEAF_FRAME", "BYTES_PER_FRAME",
              "FLAT_LAYER_GAP", "wind_field", "quat_z",
               "quat_mul", "frame_extent", "Placement", "Motion", "card_sizes", "place_leaves", "to_world",
               "land_on_ground", "choose_sides", "orient_sprite", "sprite_turns", "orient_tilt", "spread_turn_overs",
               "MODES", "LANDINGS", "perspective_planes", "flat_planes", "LAYER_MODES", "camera_of", "build_tracks",
               "PIXEL_SIZE_HOWTO")),
) for name in names}
__all__ = sorted(_HOME)


def __getattr__(name: str) -> object:
    """A public name of :mod:`.model`, :mod:`.chains` or :mod:`.build`, loading its module on first use."""
    if name not in _HOME:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{_HOME[name]}"), name)
    globals()[name] = value  # found directly from now on
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_HOME))
