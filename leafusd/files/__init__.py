"""File I/O below everything that writes: atomic files (:mod:`.atomic`), the schema checks (:mod:`.schema`), JSON
(:mod:`.jsonio`), images, video, GIF, and reading inside a folder (:mod:`.confine`). No scene format lives here:
those are :mod:`leafusd.exchange`'s."""
