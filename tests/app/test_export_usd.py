"""USD point cache: written by `export(..., usd=...)` / `--usd`, read back with pxr."""

import argparse

import numpy as np
import pytest

from app.export import add_export_args, export, run_export
from app.export._export import part_palette
from app.export._usd import sample_frames, srgb_to_linear
from app.io import write_npz_atomic
from tests.app.test_export import make_rollout

pxr = pytest.importorskip("pxr")
from pxr import Usd, UsdGeom  # noqa: E402


def make_two_objects(folder, n=600, frames=13, fps=24.0):
    """make_rollout's falling cube split into two objects (left, right); the right one's E drops
    from 3e4 to 1e3 at the middle frame (a timeline edit) while it turns fluid."""
    pos, t = make_rollout(folder, n=n, frames=frames, fps=fps)
    z = dict(np.load(folder / "trajectory.npz"))
    right = z["part"] == 1
    z["object"] = right.astype(np.int32)
    z["object_names"] = np.array(["left block", "right/block"])
    z["part_names"] = np.array(["left block/all", "right/block/all"])
    E = z["E"].copy()
    E[frames // 2 :, right] = 1e3
    z["E"] = E
    write_npz_atomic(folder / "trajectory.npz", **z)
    return pos, t, z


def _points(stage):
    return [UsdGeom.Points(p) for p in stage.Traverse() if p.IsA(UsdGeom.Points)]


@pytest.mark.parametrize("suffix", [".usdc", ".usda", ".usd"])
def test_usd_read_back(tmp_path, suffix):
    frames = 13
    pos, t, z = make_two_objects(tmp_path, frames=frames)
    out = tmp_path / f"cache{suffix}"
    s = export(tmp_path, usd=out)
    assert not (tmp_path / "control.mp4").exists()  # --usd alone writes no video
    head = out.read_bytes()[:8]
    assert head.startswith(b"#usda") if suffix == ".usda" else head == b"PXR-USDC"
    assert s["usd"]["bytes"] == out.stat().st_size and s["usd"]["prims"] == 2
    assert s["usd"]["time_sampled"] == ["E", "material"]

    stage = Usd.Stage.Open(str(out))
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.z
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (0.0, frames - 1)
    assert stage.GetTimeCodesPerSecond() == 24.0
    assert stage.GetDefaultPrim().GetPath() == "/World"
    meta = stage.GetRootLayer().customLayerData
    np.testing.assert_allclose(list(meta["physchoreo:times"]), t, rtol=0, atol=1e-12)
    assert list(meta["physchoreo:objects"]) == ["left block", "right/block"]

    prims = _points(stage)
    assert [str(p.GetPath()) for p in prims] == ["/World/left_block", "/World/right_block"]
    mid = frames // 2 + 1
    seen = []
    palette = srgb_to_linear(part_palette(2))
    for o, pts in enumerate(prims):
        ids = np.asarray(pts.GetIdsAttr().Get())
        assert np.array_equal(ids, np.nonzero(z["object"] == o)[0])
        seen.append(ids)
        n = len(ids)
        assert pts.GetPointsAttr().GetNumTimeSamples() == frames
        got = np.asarray(pts.GetPointsAttr().Get(mid))
        np.testing.assert_allclose(got, pos[mid][ids], rtol=0, atol=1e-6)
        ext = np.asarray(pts.GetExtentAttr().Get(mid))
        assert np.all(ext[0] <= got.min(axis=0)) and np.all(ext[1] >= got.max(axis=0))
        widths = np.asarray(pts.GetWidthsAttr().Get())
        assert widths.shape == (n,) and np.all(widths > 0)
        api = UsdGeom.PrimvarsAPI(pts.GetPrim())
        col = np.asarray(api.GetPrimvar("displayColor").Get())
        assert col.shape == (n, 3)
        np.testing.assert_allclose(col, np.broadcast_to(palette[o], (n, 3)), atol=1e-6)
        part = np.asarray(api.GetPrimvar("part").Get())
        assert np.array_equal(part, z["part"][ids])
        for name in ("E", "nu", "rho", "material"):
            pv = api.GetPrimvar(name)
            assert pv.GetInterpolation() == UsdGeom.Tokens.vertex
            for f in (0, mid - 2, mid - 1, mid, frames - 1):
                np.testing.assert_array_equal(np.asarray(pv.Get(f)), z[name][f][ids].astype(np.float32))
        # nu and rho never change: one value, no time samples
        assert api.GetPrimvar("nu").GetAttr().GetNumTimeSamples() == 0
        assert api.GetPrimvar("rho").GetAttr().GetNumTimeSamples() == 0
        subsets = UsdGeom.Subset.GetAllGeomSubsets(pts)
        assert len(subsets) == 1 and subsets[0].GetElementTypeAttr().Get() == UsdGeom.Tokens.point
        assert len(subsets[0].GetIndicesAttr().Get()) == n
    # the left object keeps E and material; the right one steps at the middle frame
    api_l, api_r = (UsdGeom.PrimvarsAPI(p.GetPrim()) for p in prims)
    assert api_l.GetPrimvar("E").GetAttr().GetNumTimeSamples() == 0
    assert api_r.GetPrimvar("E").GetAttr().GetNumTimeSamples() == 4  # 0, end of run, start of run, last
    assert set(np.asarray(api_r.GetPrimvar("material").Get(frames - 1)).tolist()) == {4}
    assert sorted(np.concatenate(seen).tolist()) == list(range(len(z["part"])))


def test_usd_uneven_frames_keep_real_times(tmp_path):
    make_rollout(tmp_path, n=200, frames=5)
    z = dict(np.load(tmp_path / "trajectory.npz"))
    z["times"] = np.array([0.0, 0.1, 0.15, 0.4, 0.5])
    write_npz_atomic(tmp_path / "trajectory.npz", **z)
    s = export(tmp_path, usd=tmp_path / "u.usda")
    assert s["usd"]["even_frames"] is False
    stage = Usd.Stage.Open(str(tmp_path / "u.usda"))
    assert stage.GetTimeCodesPerSecond() == pytest.approx(8.0)  # 4 intervals over 0.5 s
    assert list(stage.GetRootLayer().customLayerData["physchoreo:times"]) == list(z["times"])


def test_sample_frames_keeps_run_ends():
    a = np.array([[1.0], [1.0], [1.0], [2.0], [2.0], [3.0]])
    assert sample_frames(a) == [0, 2, 3, 4, 5]
    assert sample_frames(np.ones((6, 3))) == []
    assert sample_frames(np.full((4, 2), np.nan)) == []  # missing stays missing: no change
    assert sample_frames(np.arange(4).reshape(4, 1)) == [0, 1, 2, 3]


def test_display_color_is_linear():
    np.testing.assert_allclose(srgb_to_linear(np.array([[255, 128, 0]])), [[1.0, 0.21586, 0.0]], atol=1e-4)


@pytest.mark.parametrize("name", ["cache.abc", "cache.usdz", "cache", ".usdc"])
def test_usd_bad_extension_exit_2(tmp_path, capsys, name):
    make_rollout(tmp_path, n=100, frames=5)
    args = add_export_args(argparse.ArgumentParser()).parse_args(
        [str(tmp_path), "--usd", str(tmp_path / name)]
    )
    assert run_export(args) == 2
    err = capsys.readouterr().err
    assert "--usd" in err and ".usda" in err and "Traceback" not in err
    assert not (tmp_path / name).exists() and not (tmp_path / "control.mp4").exists()


def test_usd_cli_summary(tmp_path, capsys):
    make_rollout(tmp_path, n=300, frames=9)
    args = add_export_args(argparse.ArgumentParser()).parse_args(
        [str(tmp_path), "--usd", str(tmp_path / "sub" / "c.usdc")]
    )
    assert run_export(args) == 0
    out = capsys.readouterr().out
    assert "usd: " in out and "9 frames (time codes 0..8 at 24/s), 1 prims" in out
    assert [p.name for p in (tmp_path / "sub").iterdir()] == ["c.usdc"]  # no temp file left behind
