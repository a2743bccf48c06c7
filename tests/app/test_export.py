"""Export: videos read back (frames, fps, size, codec), rrd read back, PLY sequence via trimesh,
the z-buffer, the camera and the time resampling."""

import argparse
import json

import numpy as np
import pytest

from app.export import (
    add_export_args,
    export,
    load_trajectory,
    probe_video,
    read_rrd_column,
    read_rrd_summary,
    read_video,
    run_export,
)
from app.export._camera import Camera, camera_from_scene, default_camera
from app.export._render import SplatRenderer, depth_to_gray, tracking_colors
from app.export._trajectory import positions_at, sample_indices
from app.io import write_json_atomic, write_npz_atomic
from engine.yamlio import InputError

MATERIALS = ["elastic", "plastic", "metal", "sand", "fluid", "rigid"]


def make_rollout(folder, n=1500, frames=13, fps=24.0, scene=None, events=True):
    """A cube of particles falling under gravity, two parts, the right part turning fluid."""
    rng = np.random.default_rng(1)
    x0 = (rng.random((n, 3)) * 0.2 - 0.1).astype(np.float32)
    x0[:, 2] += 0.3
    t = np.arange(frames) / fps
    pos = np.stack([x0 - np.array([0, 0, 0.5 * 9.81 * tt**2], np.float32) for tt in t])
    part = (x0[:, 0] > 0).astype(np.int32)
    mat = np.zeros((frames, n), np.int8)
    mat[frames // 2 :, part == 1] = 4
    E = np.full((frames, n), 1e5, np.float32)
    E[:, part == 1] = 3e4
    write_npz_atomic(
        folder / "trajectory.npz",
        positions=pos,
        times=t,
        object=np.zeros(n, np.int32),
        object_names=["cube"],
        part=part,
        part_names=["cube/left", "cube/right"],
        surface=np.ones(n, bool),
        material=mat,
        material_names=MATERIALS,
        E=E,
        nu=np.full((frames, n), 0.3, np.float32),
        rho=np.full((frames, n), 1000.0, np.float32),
    )
    report = {"steps": 200, "wall_s": 1.0}
    if events:
        report["events"] = [
            {"t": float(t[frames // 2]), "target": "cube/right", "set": {"material": "fluid"}}
        ]
    if scene is not None:
        report["scene"] = str(scene)
    write_json_atomic(folder / "report.json", report)
    return pos, t


def test_video_read_back(tmp_path):
    make_rollout(tmp_path, frames=13)
    out = tmp_path / "v.mp4"
    with pytest.warns(UserWarning, match="shorter"):
        s = export(tmp_path, video=out, frames=17, fps=8, size=(160, 96))
    for path in (out, tmp_path / "v_depth.mp4"):
        meta = probe_video(path)
        assert meta["frames"] == 17
        assert meta["fps"] == pytest.approx(8.0)
        assert (meta["width"], meta["height"]) == (160, 96)
        assert meta["codec"].startswith("h264")
        assert meta["pix_fmt"].startswith("yuv420p")
    assert s["video"]["frames"] == 17 and s["depth_video"]["frames"] == 17
    frames = list(read_video(out))
    assert len(frames) == 17 and frames[0].shape == (96, 160, 3)
    lit = frames[0].max(axis=2) > 30
    assert 0.01 < lit.mean() < 0.9  # the cube is on screen, not filling everything
    # the cube falls: its lit area's mean row moves down the image
    rows = [np.nonzero(f.max(axis=2) > 30)[0].mean() for f in (frames[0], frames[12])]
    assert rows[1] > rows[0] + 2
    depth = list(read_video(tmp_path / "v_depth.mp4"))
    assert (depth[0].max(axis=2) > 0).mean() > 0.01
    assert json.loads((tmp_path / "export.json").read_text())["video"]["frames"] == 17


def test_default_video_size_and_frames(tmp_path):
    make_rollout(tmp_path, n=800, frames=121, fps=24)
    s = export(tmp_path, render="tracking")  # defaults: 121 frames, 24 fps, 1280x704, DIR/control.mp4
    meta = probe_video(tmp_path / "control.mp4")
    assert (meta["frames"], meta["fps"], meta["width"], meta["height"]) == (121, 24.0, 1280, 704)
    assert b"options: cabac=0 " in (tmp_path / "control.mp4").read_bytes()  # x264's ultrafast
    assert not (tmp_path / "control_depth.mp4").exists()
    assert s["warnings"] == []


def test_render_depth_only(tmp_path):
    make_rollout(tmp_path)
    export(tmp_path, video=tmp_path / "d.mp4", frames=5, fps=24, size=(64, 48), render="depth")
    f = next(iter(read_video(tmp_path / "d.mp4")))
    lit = f[f.max(axis=2) > 0]
    # grey: channels equal up to chroma noise
    assert lit.size and np.abs(lit.astype(int) - lit.mean(axis=1, keepdims=True)).max() < 24
    assert not (tmp_path / "d_depth.mp4").exists()


@pytest.mark.parametrize(
    ("argv", "field"),
    [
        (["--frames", "120"], "--frames"),
        (["--frames", "1"], "--frames"),
        (["--size", "1280x700"], "--size"),
        (["--size", "0x16"], "--size"),
        (["--fps", "0"], "--fps"),
    ],
)
def test_bad_settings_exit_2(tmp_path, capsys, argv, field):
    make_rollout(tmp_path)
    parser = add_export_args(argparse.ArgumentParser())
    args = parser.parse_args([str(tmp_path), "--video", str(tmp_path / "v.mp4"), *argv])
    assert run_export(args) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err
    assert not (tmp_path / "v.mp4").exists()


def test_missing_rollout_exit_2(tmp_path, capsys):
    args = add_export_args(argparse.ArgumentParser()).parse_args([str(tmp_path / "nope")])
    assert run_export(args) == 2
    assert "trajectory.npz" in capsys.readouterr().err


def test_cli_ok(tmp_path, capsys):
    make_rollout(tmp_path)
    args = add_export_args(argparse.ArgumentParser()).parse_args(
        [str(tmp_path), "--video", str(tmp_path / "c.mp4"), "--frames", "9", "--size", "64x32", "--stretch"]
    )
    assert run_export(args) == 0
    out = capsys.readouterr()
    assert "9 frames" in out.out and "h264" in out.out
    assert "shorter" not in out.err  # --stretch spreads the rollout: nothing held, no warning


def test_rrd_read_back(tmp_path):
    pos, t = make_rollout(tmp_path, n=500, frames=13)
    export(tmp_path, rrd=tmp_path / "r.rrd")
    summary = read_rrd_summary(tmp_path / "r.rrd")
    assert {"/particles", "/energy/kinetic", "/energy/total", "/stats/dt", "/events"} <= set(summary)
    for col in ("Points3D:positions", "Points3D:colors", "E", "nu", "rho", "material"):
        assert col in summary["/particles"]["columns"]
    got = read_rrd_column(tmp_path / "r.rrd", "particles", "Points3D:positions")
    assert len(got) == 13
    np.testing.assert_allclose(got[7], pos[7], rtol=0, atol=1e-6)
    mat = read_rrd_column(tmp_path / "r.rrd", "particles", "material")
    assert len(mat) == 13 and mat[0].max() == 0 and mat[-1].max() == 4
    E = read_rrd_column(tmp_path / "r.rrd", "particles", "E")
    assert set(np.unique(E[3]).tolist()) == {3e4, 1e5}
    ke = read_rrd_column(tmp_path / "r.rrd", "energy/kinetic", "Scalars:scalars")
    assert len(ke) == 13 and float(ke[-1][0]) > float(ke[1][0]) > 0  # speeds up while falling
    ev = read_rrd_column(tmp_path / "r.rrd", "events", "TextLog:text")
    assert len(ev) == 1 and "fluid" in str(ev[0][0])


def test_ply_sequence(tmp_path):
    import trimesh

    pos, t = make_rollout(tmp_path, n=400, frames=7)
    (tmp_path / "ply").mkdir()
    (tmp_path / "ply" / "frame_00099.ply").write_bytes(b"stale")
    export(tmp_path, ply=tmp_path / "ply")
    files = sorted((tmp_path / "ply").glob("*.ply"))
    assert len(files) == 7
    cloud = trimesh.load(files[5])
    np.testing.assert_allclose(np.asarray(cloud.vertices), pos[5], atol=1e-6)
    raw = cloud.metadata["_ply_raw"]["vertex"]["data"]
    assert np.all(raw["E"][raw["part"] == 1] == np.float32(3e4))
    assert set(np.unique(raw["material"]).tolist()) == {0, 4}
    assert np.asarray(cloud.colors).shape == (400, 4)
    frames = json.loads((tmp_path / "ply" / "frames.json").read_text())["frames"]
    assert [f["time"] for f in frames] == pytest.approx(list(t))


def test_zbuffer_nearest_wins_regardless_of_order():
    cam = Camera((0.0, -2.0, 0.0), (0.0, 0.0, 0.0), 40.0)
    pts = np.array([[0, 0, 0], [0, -1, 0], [0, 1, 0]], np.float32)  # same ray, depths 2, 1, 3
    cols = np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255]], np.uint8)
    r = SplatRenderer(cam, 32, 32, splat_radius=0.01)
    for order in ([0, 1, 2], [2, 0, 1], [1, 2, 0]):
        rgb, depth = r.render(pts[order], cols[order])
        assert tuple(rgb[16, 16]) == (0, 255, 0)
        assert depth[16, 16] == pytest.approx(1.0)
    assert np.isinf(depth[0, 0]) and tuple(rgb[0, 0]) == (0, 0, 0)
    g = depth_to_gray(depth, 0.5, 3.5)
    assert g[16, 16, 0] > 128 and g[0, 0, 0] == 0


def test_each_render_is_a_new_frame_on_the_background():
    """The writers keep the arrays handed to them: every render returns frames of its own, on
    the background colour, and leaves the renderer's empty frames empty."""
    cam = Camera((0.0, -2.0, 0.0), (0.0, 0.0, 0.0), 40.0)
    r = SplatRenderer(cam, 32, 24, splat_radius=0.02, background=(10, 20, 30))
    pts = np.zeros((1, 3), np.float32)
    a_rgb, a_depth = r.render(pts, np.full((1, 3), 255, np.uint8))
    b_rgb, b_depth = r.render(pts + np.float32([0.3, 0, 0]), np.full((1, 3), 128, np.uint8))
    for a, b in ((a_rgb, b_rgb), (a_depth, b_depth)):
        assert not np.shares_memory(a, b)
    assert tuple(a_rgb[12, 16]) == (255, 255, 255) and tuple(b_rgb[12, 16]) == (10, 20, 30)
    assert tuple(a_rgb[0, 0]) == (10, 20, 30) and np.isinf(a_depth[0, 0])
    again = r.render(np.full((1, 3), 50.0, np.float32), np.full((1, 3), 7, np.uint8))
    assert (again[0] == np.array([10, 20, 30], np.uint8)).all() and np.isinf(again[1]).all()


def test_export_keeps_freed_memory_on_glibc():
    import platform

    from app.export._export import keep_freed_memory

    if platform.system() != "Linux" or platform.libc_ver()[0] != "glibc":
        pytest.skip("mallopt is glibc's")
    assert keep_freed_memory()


def test_splat_grows_when_near():
    pts = np.zeros((1, 3), np.float32)
    col = np.array([[200, 200, 200]], np.uint8)
    far = SplatRenderer(Camera((0, -4.0, 0), (0, 0, 0), 40.0), 64, 64, 0.02).render(pts, col)[0]
    near = SplatRenderer(Camera((0, -0.5, 0), (0, 0, 0), 40.0), 64, 64, 0.02).render(pts, col)[0]
    assert (near[..., 0] > 0).sum() > (far[..., 0] > 0).sum() >= 1


def test_camera_projection_and_default_framing():
    cam = Camera((1.5, -1.5, 1.0), (0.0, 0.0, 0.2), 45.0)
    u, v, z = cam.project(np.array([[0.0, 0.0, 0.2], [0.0, 0.0, 0.5]]), 1280, 704)
    assert u[0] == pytest.approx(640, abs=1e-3) and v[0] == pytest.approx(352, abs=1e-3)
    assert v[1] < v[0]  # higher in the world is higher in the image
    lo, hi = np.array([-0.3, -0.2, 0.0]), np.array([0.3, 0.2, 0.6])
    d = default_camera(lo, hi, 1280, 704)
    corners = np.array([[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])])
    u, v, z = d.project(corners, 1280, 704)
    assert np.all(z > 0) and np.all((u > 0) & (u < 1280) & (v > 0) & (v < 704))


def test_scene_camera_block(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("objects: []\ncamera:\n  position: [2, 0, 1e0]\n  look_at: [0, 0, 0]\n  fov: 30\n")
    cam = camera_from_scene(scene)
    assert cam == Camera((2.0, 0.0, 1.0), (0.0, 0.0, 0.0), 30.0)
    bad = tmp_path / "b.yaml"
    bad.write_text("objects: []\ncamera:\n  position: [2, 0]\n  fov: 200\n")
    with pytest.raises(InputError) as e:
        camera_from_scene(bad)
    msg = str(e.value)
    assert "camera.position" in msg and "camera.fov" in msg and ":3" in msg
    (tmp_path / "none.yaml").write_text("objects: []\n")
    assert camera_from_scene(tmp_path / "none.yaml") is None


def test_export_uses_scene_camera_from_report(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text("objects: []\ncamera:\n  position: [0, -3, 0.3]\n  look_at: [0, 0, 0.3]\n  fov: 20\n")
    make_rollout(tmp_path, scene=scene)
    s = export(tmp_path, video=tmp_path / "v.mp4", frames=5, size=(64, 64), render="tracking")
    assert s["camera"]["fov"] == 20.0 and "scene" in s["camera"]["source"]


def test_time_resampling_is_linear():
    times = np.array([0.0, 0.1, 0.2])
    i0, i1, w = sample_indices(times, np.array([0.0, 0.05, 0.2, 0.5]))
    assert list(i0) == [0, 0, 1, 1] and list(i1) == [1, 1, 2, 2]
    assert w == pytest.approx([0.0, 0.5, 1.0, 1.0])


def test_positions_at_midpoint(tmp_path):
    pos, t = make_rollout(tmp_path, n=50, frames=5)
    traj = load_trajectory(tmp_path)
    mid = positions_at(traj, 0.5 * (t[1] + t[2]))
    np.testing.assert_allclose(mid, 0.5 * (pos[1] + pos[2]), atol=1e-6)


def test_tracking_colors_span_box():
    x = np.array([[0, 0, 0], [1, 2, 3], [0.5, 1, 1.5]], np.float32)
    c = tracking_colors(x)
    assert c.tolist() == [[0, 0, 0], [255, 255, 255], [128, 128, 128]]
    flat = tracking_colors(np.array([[0, 0, 1], [1, 1, 1]], np.float32))
    assert flat[:, 2].tolist() == [128, 128]


@pytest.mark.benchmark
def test_render_speed_50k_121_frames(tmp_path):
    """121 frames of 50k points at 1280x704 (tracking + depth) in well under two minutes."""
    import time

    make_rollout(tmp_path, n=50_000, frames=121)  # 121 distinct frames: nothing is held
    t0 = time.perf_counter()
    s = export(tmp_path, video=tmp_path / "v.mp4")
    wall = time.perf_counter() - t0
    print(f"render {s['render']['render_s']:.1f} s encode {s['render']['encode_s']:.1f} s total {wall:.1f} s")
    assert wall < 120


def test_non_finite_positions_are_skipped(tmp_path):
    pos, t = make_rollout(tmp_path, n=300, frames=5)
    pos = pos.copy()
    pos[3:, :10] = np.nan  # a partly diverged rollout
    with np.load(tmp_path / "trajectory.npz") as z:
        data = {k: z[k] for k in z.files}
    data["positions"] = pos
    write_npz_atomic(tmp_path / "trajectory.npz", **data)
    with pytest.warns(UserWarning, match="non-finite"):
        s = export(tmp_path, video=tmp_path / "v.mp4", rrd=tmp_path / "r.rrd", frames=5, size=(64, 48))
    assert s["video"]["frames"] == 5 and s["rrd"]["frames"] == 5


def test_rrd_events_are_described_from_the_timeline(tmp_path):
    make_rollout(tmp_path, n=100, frames=5, events=False)
    tl = tmp_path / "tl.yaml"
    tl.write_text("keyframes:\n  - t: 0.1\n    target: cube/right\n    set: {material: fluid}\n")
    report = {
        "events": [{"index": 0, "line": 2, "t": 0.1}],
        "timeline": str(tl),
        "diverged": {"step": 9, "time": 0.15, "frame": 3, "reason": "non-finite particle state"},
    }
    write_json_atomic(tmp_path / "report.json", report)
    export(tmp_path, rrd=tmp_path / "r.rrd")
    ev = [str(v[0]) for v in read_rrd_column(tmp_path / "r.rrd", "events", "TextLog:text")]
    assert len(ev) == 2
    assert "keyframe 0 (line 2)" in ev[0] and "fluid" in ev[0] and "cube/right" in ev[0]
    assert "diverged" in ev[1] and "non-finite" in ev[1]


# --- Wan-Fun trajectory control, reference image, Wan-Fun / ComfyUI folder ------------------


def _scene_with_camera(tmp_path):
    scene = tmp_path / "s.yaml"
    scene.write_text(
        "objects:\n  - name: cube\n    prompt: a wobbly green jelly cube\n"
        "camera:\n  position: [0.9, -0.9, 0.6]\n  look_at: [0, 0, 0.25]\n  fov: 45\n"
    )
    return scene


def test_trajectory_blobs_at_projected_positions(tmp_path):
    from app.export._blobs import blob_radius_px

    make_rollout(tmp_path, n=1200, frames=13, scene=_scene_with_camera(tmp_path))
    out = tmp_path / "traj.mp4"
    W, H = 384, 224
    s = export(tmp_path, trajectory=out, frames=9, fps=24, size=(W, H))
    assert not (tmp_path / "control.mp4").exists()  # only what was asked for
    meta = probe_video(out)
    assert (meta["frames"], meta["width"], meta["height"]) == (9, W, H)
    tv = s["trajectory_video"]
    track = np.asarray(tv["particles"])
    r = tv["radius_px"]
    # VideoX-Fun's size: 50 px at 1280x720, with the square root of the pixel count
    assert r == blob_radius_px(W, H) == 15 and tv["sigma_px"] == pytest.approx(0.4 * r)
    assert blob_radius_px(1280, 720) == 50 and blob_radius_px(1280, 704) == 49
    assert 3 <= tv["points"] == len(track) <= 16
    c = s["camera"]
    cam = Camera(tuple(c["position"]), tuple(c["look_at"]), c["fov"])
    traj = load_trajectory(tmp_path)
    frames = list(read_video(out))
    u0, v0, _ = cam.project(traj.positions[0][track], W, H)
    gap = np.hypot(u0[:, None] - u0[None], v0[:, None] - v0[None]) + 1e9 * np.eye(len(track))
    assert gap.min() >= 2 * r - 1e-3  # sparse: blobs do not overlap in the first frame
    yy, xx = np.mgrid[0:H, 0:W]
    for k in (0, 8):
        u, v, _ = cam.project(positions_at(traj, k / 24.0)[track], W, H)
        g = frames[k].astype(float).mean(axis=2)
        inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
        iu, iv = u[inside].astype(int), v[inside].astype(int)
        # the tracked points are visible (the cube's near side): white at their pixel
        assert (g[iv, iu] > 200).mean() > 0.6
        # beyond a blob radius from every projected point the frame is black
        d2 = np.min((xx[..., None] + 0.5 - u) ** 2 + (yy[..., None] + 0.5 - v) ** 2, axis=2)
        far = d2 > (r + 2) ** 2
        assert far.mean() > 0.5 and g[far].max() < 16
    # the cube falls: the blobs move down the image
    rows = [np.nonzero(f.mean(axis=2) > 120)[0].mean() for f in (frames[0], frames[8])]
    assert rows[1] > rows[0] + 3


def test_reference_image_not_blank(tmp_path):
    from PIL import Image

    make_rollout(tmp_path, n=1500, frames=5, scene=_scene_with_camera(tmp_path))
    png = tmp_path / "ref.png"
    s = export(tmp_path, reference_image=png, size=(160, 96))
    img = np.asarray(Image.open(png).convert("RGB")).astype(float)
    assert img.shape == (96, 160, 3) and s["reference_image"]["frame"] == 0
    assert img.std() > 10  # shaded object over a floor and backdrop, not a flat image
    c = s["camera"]
    cam = Camera(tuple(c["position"]), tuple(c["look_at"]), c["fov"])
    u, v, _ = cam.project(load_trajectory(tmp_path).positions[0], 160, 96)
    obj = np.zeros((96, 160), bool)
    obj[np.clip(v.astype(int), 0, 95), np.clip(u.astype(int), 0, 159)] = True
    assert 0.005 < obj.mean() < 0.9
    # the object's pixels differ from the rest, and are shaded (not one flat colour)
    assert np.abs(img[obj].mean(axis=0) - img[~obj].mean(axis=0)).max() > 15
    assert img[obj].mean(axis=1).std() > 3


def test_wan_fun_folder(tmp_path, capsys):
    make_rollout(tmp_path, n=600, frames=13, scene=_scene_with_camera(tmp_path))
    wf = tmp_path / "wanfun"
    args = add_export_args(argparse.ArgumentParser()).parse_args(
        [str(tmp_path), "--wan-fun", str(wf), "--frames", "13", "--size", "128x64"]
    )
    assert run_export(args) == 0
    assert "sample_size [64, 128]" in capsys.readouterr().out
    for name in ("control_depth.mp4", "control_tracking.mp4", "control_trajectory.mp4"):
        meta = probe_video(wf / name)
        assert (meta["frames"], meta["fps"], meta["width"], meta["height"]) == (13, 24.0, 128, 64)
    assert (wf / "reference.png").stat().st_size > 0
    settings = json.loads((wf / "videox_fun.json").read_text())
    assert settings["sample_size"] == [64, 128]  # VideoX-Fun reads [height, width]
    assert settings["video_length"] == 13 and settings["fps"] == 24.0
    assert settings["control_video"] == "control_depth.mp4" and settings["ref_image"] == "reference.png"
    prompt = (wf / "prompt.txt").read_text()
    assert "wobbly green jelly cube" in prompt.lower()
    readme = (wf / "README.md").read_text()
    assert "sample_size         = [64, 128]" in readme and "Wan22FunControlToVideo" in readme
    assert str((wf / "control_depth.mp4").resolve()) in readme


def test_wan_fun_defaults_are_the_5b_control_setting(tmp_path):
    from app.export._wanfun import write_bundle_texts

    s = write_bundle_texts(tmp_path, "a cube", 121, 24.0, (1280, 704))
    assert s["sample_size"] == [704, 1280] and s["video_length"] == 121


@pytest.mark.parametrize(
    ("argv", "field"),
    [(["--trajectory", "t.avi"], "--trajectory"), (["--reference-image", "r.jpg"], "--reference-image")],
)
def test_new_outputs_bad_suffix_exit_2(tmp_path, capsys, argv, field):
    make_rollout(tmp_path, n=100)
    args = add_export_args(argparse.ArgumentParser()).parse_args([str(tmp_path), *argv])
    assert run_export(args) == 2
    err = capsys.readouterr().err
    assert field in err and "Traceback" not in err


def test_estimate_spacing_lives_with_the_trajectory():
    import app.export._trajectory as tr
    import app.export._usd as usd

    assert usd.estimate_spacing is tr.estimate_spacing


def test_splats_just_outside_the_frame_neither_crash_nor_wrap():
    # big splats of points just past the right and bottom edges: they may reach into the image
    # near those edges, never the opposite edge (no wrap into the next row)
    cam = Camera((0, -1.0, 0), (0, 0, 0), 40.0)
    W, H = 64, 48
    f = cam.focal_px(H)
    pts = np.array([[(W / 2 + 4.5) / f, 0, -(H / 2 + 4.5) / f], [(W / 2 + 4.5) / f, 0, 0]], np.float32)
    rgb, depth = SplatRenderer(cam, W, H, 0.15).render(pts, np.full((2, 3), 255, np.uint8))  # 6 px
    lit = rgb[..., 0] > 0
    assert lit.any() and not lit[:, : W // 2].any() and not lit[: H // 4].any()
    assert np.isfinite(depth[lit]).all()
