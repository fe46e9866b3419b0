"""leafusd: learn how flat objects fall from video, generate new falling motion with self-organizing maps,
and ship it as animated USD and glTF assets."""

__version__ = "0.1.0"
