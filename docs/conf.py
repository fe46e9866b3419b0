"""Sphinx configuration of the leafusd documentation: ``make docs`` builds it into docs/_build/html.

The pages are Markdown (MyST). The CLI reference is generated from the parser (sphinx-argparse) and the scene key
table from schemas/scene.schema.json (``_ext/scene_keys.py``), so neither can drift from the code.
"""

import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
sys.path.insert(0, str(DOCS.parent))  # this checkout's leafusd, for sphinx-argparse
sys.path.insert(0, str(DOCS / "_ext"))

from leafusd import __version__  # noqa: E402

project = "leafusd"
author = "the leafusd developers"
copyright = "the leafusd developers, MIT licence"
release = version = __version__

extensions = ["myst_parser", "sphinxarg.ext", "scene_keys"]
source_suffix = {".md": "markdown"}
root_doc = "index"
# the figure scripts and the images live here too; only the Markdown pages are sources
exclude_patterns = ["_build", "_ext", "images/*.md"]
myst_enable_extensions = ["colon_fence", "deflist", "dollarmath"]
smartquotes = False  # option names keep their two hyphens
myst_heading_anchors = 3
nitpicky = True

html_theme = "furo"
html_title = f"leafusd {release}"
html_static_path: list[str] = []
