"""The names and defaults that the commands offer, in a module that imports nothing.

The CLI builds its parser (choices, defaults, help texts) from these, so that starting any command, or asking
for ``--help``, loads neither OpenCV, numba, USD nor NumPy: each command imports what it uses when it runs. The
modules that act on a choice import it from here (``leafusd.files.video.CODECS`` is this ``CODECS``), or,
where their own table holds code (``leafusd.synth.KINDS``, ``leafusd.extract.BACKGROUNDS``), have keys that
``tests/test_cli.py`` holds equal to the names here.
"""

from __future__ import annotations

#: The objects ``synth`` can drop; ``leafusd.synth.KINDS`` holds each one's shape, size and wall.
KINDS = ("leaf", "petal", "paper")

#: The presets of ``synth --conditions``: none, a real camera's conditions, or those plus a hard appearance that
#: every clip draws for itself (``leafusd.synth.PRESETS`` holds what each sets).
CONDITION_PRESETS = ("clean", "real", "hard")

#: The patterns ``synth --texture`` puts on the object: veins (the leaf scans' own, strengthened), stripes, blotches.
TEXTURES = ("none", "veins", "stripes", "blotches")

#: codec name -> (OpenCV fourcc, or None for imageio-ffmpeg's libx264; file suffix).
#: h264 (CRF 10, tuned to keep grain, 4:2:0: plays everywhere) keeps most of the sensor noise at ~1 MB a clip;
#: FFV1 is lossless at ~17 MB a clip (in AVI: Matroska stamps a random segment id, so bytes would differ).
CODECS = {"h264": (None, ".mp4"), "ffv1": ("FFV1", ".avi"), "mjpg": ("MJPG", ".avi")}

#: The background models of ``extract``; ``leafusd.extract.BACKGROUNDS`` holds their code.
BACKGROUNDS = ("median", "mog2", "cnt", "gsoc")

#: How far a shadow's ratio to the wall may differ between channels (log units), by default: the light that
#: still reaches a shadow (the room's) is not quite the colour of the lamp's that it lost. Sky-lit shadows
#: outdoors are bluer, by up to 0.3-0.5 (``--shadow-chroma``); leaves differ from their wall by 0.6 and more.
SHADOW_CHROMA = 0.15

#: ``auto`` instancing picks USD's PointInstancer above this many leaves.
AUTO_POINTINSTANCER = 2000
INSTANCING = {"xform": "one Xform per leaf", "pointinstancer": "one UsdGeom.PointInstancer",
              "auto": "pointinstancer above AUTO_POINTINSTANCER leaves, else xform"}

#: The packages ``export --package`` writes beside the assets.
PACKAGES = {"upm": "a Unity package (package.json, Runtime/ with the .glb and .usdz)"}
