"""All-or-nothing output writing."""

from __future__ import annotations

from pathlib import Path

import pytest

from hemofmu.output.files import json_writer, write_outputs


def test_all_files_written(tmp_path: Path) -> None:
    out = tmp_path / "run"
    written = write_outputs(out, {
        "a.json": json_writer({"x": 1.5}),
        "b.txt": lambda p: p.write_text("hello"),
    })
    assert written == [out / "a.json", out / "b.txt"]
    assert (out / "a.json").read_text() == '{\n  "x": 1.5\n}\n'
    assert (out / "b.txt").read_text() == "hello"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run"]


def test_failing_writer_leaves_no_partial_output(tmp_path: Path) -> None:
    out = tmp_path / "run"

    def broken(path: Path) -> None:
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        write_outputs(out, {"a.json": json_writer({"x": 1}), "b.png": broken})
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []
