"""Feature extraction from video: background subtraction, one tracked object per frame, the paper's features.

The paper's method, made robust to what a real shoot adds, each stage by construction and each in its module
(the derivations are in each module's docstring):

- :mod:`.background` -- the clip's background ``B``: the per-pixel median of frames spread over it.
- :mod:`.camera` -- the camera model ``B_f(x) = g_f · B(x - s_f)``: each frame's shake ``s_f`` (sub-pixel
  registration) and light ``g_f`` (flicker, exposure drift), and the noise of a difference from it.
- :mod:`.shadow` -- which changed pixels are the wall in the object's cast shadow: the wall's texture seen
  through it, else its ratio and hue.
- :mod:`.segment` -- the moving regions of a frame, their shadows taken out and their pieces grouped, and the
  object's soft coverage.
- :mod:`.track` -- of several moving regions, the one that continues the track.
- :mod:`.blur` -- the clip's exposure estimated from the smear along the motion, when none is given.
- :mod:`.clip` -- one clip through those steps, measured (:func:`leafusd.features.alpha_features`) and split
  into sequences around the frames left out.
- :mod:`.overlay` -- what was measured, drawn on the frames.
- :mod:`.command` -- the ``extract`` command over many inputs.

:mod:`leafusd.extract` gathers the public names of them all (``from leafusd import extract``).
"""
