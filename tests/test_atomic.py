"""Atomic writes: a failure mid-write leaves the old file whole and no temporary behind."""

import pytest

from ratslam.atomic import atomic_open, write_text_atomic


def test_failed_write_keeps_the_old_file_and_leaves_no_temporary(tmp_path):
    target = tmp_path / "map.json"
    write_text_atomic(target, "old contents\n")
    with pytest.raises(RuntimeError):
        with atomic_open(target, "w") as handle:
            handle.write("half of the new")
            raise RuntimeError("killed")
    assert target.read_text() == "old contents\n"
    assert [p.name for p in tmp_path.iterdir()] == ["map.json"]


def test_successful_write_replaces_the_file(tmp_path):
    target = tmp_path / "deep" / "state.bin"
    with atomic_open(target, "wb") as handle:
        handle.write(b"\x00\x01")
    assert target.read_bytes() == b"\x00\x01"


def test_read_modes_are_refused(tmp_path):
    with pytest.raises(ValueError):
        with atomic_open(tmp_path / "x", "r"):
            pass


def test_written_files_are_ordinary_readable_data_files(tmp_path):
    target = write_text_atomic(tmp_path / "results.json", "{}\n")
    assert target.stat().st_mode & 0o777 == 0o644
