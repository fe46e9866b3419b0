"""Words for counts, shared by every command's summary (the foundation layer: the core's stage lines use it too)."""

from __future__ import annotations


def plural(count: int, word: str, many: str | None = None) -> str:
    """``1 clip``, ``2 clips``: a count with its noun (``many``: the plural, when it is not ``word + "s"``)."""
    return f"{count} {word if count == 1 else many or word + 's'}"
