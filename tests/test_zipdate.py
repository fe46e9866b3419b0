"""files.zipdate: every entry of a zip gets the zip epoch as its date, in place, nothing else changes."""

from __future__ import annotations

import zipfile

import pytest

from leafusd.files.zipdate import fix_zip_dates


def test_dates_become_the_epoch_and_the_data_and_offsets_stay(tmp_path):
    path = tmp_path / "a.zip"
    with zipfile.ZipFile(path, "w") as z:
        for i, name in enumerate(["root.usdc", "0/front.png", "deep/back.png"]):
            info = zipfile.ZipInfo(name, date_time=(2026, 12, 25, 8, 30, 2 * i))
            info.extra = b"\x00\x00\x04\x00pad!"  # an extra field (the packager pads with one)
            info.comment = b"c" * i
            z.writestr(info, f"data {i}" * 100)
    before = [(i.filename, i.header_offset, i.CRC) for i in zipfile.ZipFile(path).infolist()]
    size = path.stat().st_size
    fix_zip_dates(path)
    z = zipfile.ZipFile(path)
    assert [(i.filename, i.header_offset, i.CRC) for i in z.infolist()] == before and path.stat().st_size == size
    assert {i.date_time for i in z.infolist()} == {(1980, 1, 1, 0, 0, 0)} and z.testzip() is None
    # the local headers carry the date too (zipfile reads the central one above)
    raw = path.read_bytes()
    for info in z.infolist():
        assert raw[info.header_offset + 10:info.header_offset + 14] == b"\x00\x00\x21\x00"
    assert [z.read(n) for n in z.namelist()] == [f"data {i}".encode() * 100 for i in range(3)]


def test_a_file_that_is_not_a_zip_is_refused(tmp_path):
    path = tmp_path / "a.usdz"
    path.write_bytes(b"not a zip")
    with pytest.raises(zipfile.BadZipFile):
        fix_zip_dates(path)
