import json
import os

import numpy as np
import pytest

from app.io import (
    atomic_path,
    write_bytes_atomic,
    write_json_atomic,
    write_npz_atomic,
    write_text_atomic,
)


def _leftovers(folder):
    return [p for p in os.listdir(folder) if p.endswith(".tmp") or ".tmp." in p]


def test_bytes_and_text(tmp_path):
    p = write_bytes_atomic(tmp_path / "sub" / "a.bin", b"\x00\x01")
    assert p.read_bytes() == b"\x00\x01"
    write_text_atomic(tmp_path / "a.txt", "héllo")
    assert (tmp_path / "a.txt").read_text(encoding="utf-8") == "héllo"
    write_text_atomic(tmp_path / "a.txt", "second")
    assert (tmp_path / "a.txt").read_text() == "second"
    assert _leftovers(tmp_path) == [] and _leftovers(tmp_path / "sub") == []


def test_json_numpy_and_nonfinite(tmp_path):
    write_json_atomic(
        tmp_path / "r.json",
        {
            "a": np.float32(1.5),
            "b": np.arange(3),
            "c": float("nan"),
            "d": [np.int64(2), float("inf")],
            "e": tmp_path,
        },
    )
    d = json.loads((tmp_path / "r.json").read_text())
    assert d == {"a": 1.5, "b": [0, 1, 2], "c": None, "d": [2, None], "e": str(tmp_path)}


def test_npz_roundtrip_keeps_name(tmp_path):
    x = np.random.default_rng(0).random((4, 5, 3)).astype(np.float32)
    write_npz_atomic(tmp_path / "traj.npz", positions=x, names=["a", "b"])
    with np.load(tmp_path / "traj.npz") as z:
        assert np.array_equal(z["positions"], x) and list(z["names"]) == ["a", "b"]
    write_npz_atomic(tmp_path / "noext", compressed=True, a=np.zeros(3))
    assert (tmp_path / "noext").exists() and not (tmp_path / "noext.npz").exists()


def test_failure_keeps_old_file_and_no_temp(tmp_path):
    target = tmp_path / "r.json"
    write_json_atomic(target, {"ok": 1})
    with pytest.raises(TypeError):
        write_json_atomic(target, {"bad": object()})
    assert json.loads(target.read_text()) == {"ok": 1}
    assert _leftovers(tmp_path) == []


def test_atomic_path(tmp_path):
    target = tmp_path / "v.mp4"
    with atomic_path(target) as tmp:
        assert tmp.suffix == ".mp4" and tmp.parent == tmp_path
        tmp.write_bytes(b"x")
        assert not target.exists()
    assert target.read_bytes() == b"x"
    with pytest.raises(RuntimeError), atomic_path(target) as tmp:
        tmp.write_bytes(b"y")
        raise RuntimeError
    assert target.read_bytes() == b"x" and _leftovers(tmp_path) == []
