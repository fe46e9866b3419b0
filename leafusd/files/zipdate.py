"""Zip archives that are the same bytes on every run: each entry's modification time is set to one fixed date.

USD's packager stamps every .usdz entry with the clock's time, so two exports of the same inputs and seed
differed in their headers alone. The dates are patched in place (two bytes of time and two of date in each local
and central header), because rewriting the archive would move the entries' data off the 64-byte alignment a
.usdz needs. The date is the zip format's epoch, 1980-01-01 00:00, as reproducible builds use (strip-nondeterminism).
"""

from __future__ import annotations

import os
import struct
import zipfile

#: MS-DOS date and time of 1980-01-01 00:00:00: day 1, month 1, year 0 (1980); time 0.
DOS_DATE = (0 << 9) | (1 << 5) | 1
DOS_TIME = 0

_LOCAL = b"PK\x03\x04"
_CENTRAL = b"PK\x01\x02"


def fix_zip_dates(path: str | os.PathLike) -> None:
    """Set the modification date of every entry of the zip archive at ``path`` to 1980-01-01 00:00, in place.

    Parameters
    ----------
    path : path-like
        A zip archive (a .usdz) the caller has just written and holds; nothing but the date fields changes.

    Raises
    ------
    zipfile.BadZipFile
        When a header is not where the archive's directory says.
    """
    with zipfile.ZipFile(path) as archive:
        infos = archive.infolist()
        directory = archive.start_dir
    with open(path, "r+b") as f:
        for info in infos:
            _patch(f, info.header_offset, _LOCAL, 10)
        offset = directory
        for _ in infos:
            name, extra, comment = _patch(f, offset, _CENTRAL, 12, lengths_at=28)
            offset += 46 + name + extra + comment


def _patch(f, offset: int, signature: bytes, at: int, *, lengths_at: int | None = None) -> tuple[int, int, int]:
    f.seek(offset)
    head = f.read(46)
    if head[:4] != signature:
        raise zipfile.BadZipFile(f"no zip header at byte {offset}")
    f.seek(offset + at)
    f.write(struct.pack("<HH", DOS_TIME, DOS_DATE))
    if lengths_at is None:
        return 0, 0, 0
    return struct.unpack_from("<HHH", head, lengths_at)
