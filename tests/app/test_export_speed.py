"""The export's fast paths give what the plain ones give: the renderer's kept buffers, the probe's
packet count."""

from __future__ import annotations

import numpy as np
import pytest

from app.export._camera import default_camera
from app.export._render import _OFFSETS, MAX_RADIUS_PX, NEAR_CLIP, SplatRenderer, tracking_colors


def _reference_render(r: SplatRenderer, x: np.ndarray, colors: np.ndarray):
    """Whole-frame z-buffer and winner buffers, filled afresh (the renderer's plain form)."""
    W, H = r.width, r.height
    u, v, z = r.camera.project(x, W, H)
    m = MAX_RADIUS_PX
    ok = (z > NEAR_CLIP) & np.isfinite(u) & np.isfinite(v) & (u > -m) & (u < W + m) & (v > -m) & (v < H + m)
    idx = np.nonzero(ok)[0]
    z = z[idx]
    pad = 2 * m
    Wp, Hp = W + 2 * pad, H + 2 * pad
    base = (np.floor(v[idx]).astype(np.int64) + pad) * Wp + (np.floor(u[idx]).astype(np.int64) + pad)
    rad = np.clip(np.rint(r._f * r.splat_radius / z - 0.5), 0, m).astype(np.int8)
    pix, src = [], []
    for rr in np.unique(rad):
        sel = np.nonzero(rad == rr)[0]
        dx, dy = _OFFSETS[int(rr)]
        off = dy.astype(np.int64) * Wp + dx
        pix.append((base[sel, None] + off[None, :]).ravel())
        src.append(np.repeat(sel, off.size))
    depth = np.full(Hp * Wp, np.inf, np.float32)
    winner = np.full(Hp * Wp, -1, np.int64)
    if pix:
        p, s = np.concatenate(pix), np.concatenate(src)
        zz = z[s]
        np.minimum.at(depth, p, zz)
        win = zz <= depth[p]
        winner[p[win]] = idx[s[win]]
    depth = depth.reshape(Hp, Wp)[pad : pad + H, pad : pad + W]
    winner = winner.reshape(Hp, Wp)[pad : pad + H, pad : pad + W]
    palette = np.concatenate([colors, np.zeros((1, 3), np.uint8)])
    return palette[winner], depth


def test_renderer_with_kept_buffers_draws_what_a_fresh_one_draws():
    rng = np.random.default_rng(0)
    x0 = rng.uniform([-0.2, -0.2, 0.0], [0.2, 0.2, 0.3], size=(4000, 3)).astype(np.float32)
    x0[:20] = x0[0]  # coincident points: equal depths at the same pixels
    cam = default_camera(x0.min(0) + 0.1, x0.max(0) - 0.1, 320, 176)  # some points outside the frame
    colors = tracking_colors(x0)
    r = SplatRenderer(cam, 320, 176, 0.01)
    frames = [x0, x0 + np.float32([0.03, 0.0, -0.02]), x0 * np.float32(1.3), x0]
    first = None
    for x in frames:
        rgb, depth = r.render(x, colors)
        ref_rgb, ref_depth = _reference_render(SplatRenderer(cam, 320, 176, 0.01), x, colors)
        assert np.array_equal(rgb, ref_rgb)
        assert np.array_equal(depth, ref_depth)
        assert np.isfinite(depth).any() and (~np.isfinite(depth)).any()
        first = (rgb, depth) if first is None else first
    assert np.array_equal(r.render(frames[0], colors)[0], first[0])
    assert np.isinf(r._zbuf).all() and (r._wbuf == -1).all()  # every touched pixel reset


def test_probe_counts_packets_as_decoding_does(tmp_path):
    from app.export._video import VideoWriter, count_frames, probe_video

    path = tmp_path / "v.mp4"
    with VideoWriter(path, 64, 48, 24.0) as w:
        for k in range(9):
            w.write(np.full((48, 64, 3), 20 * k, np.uint8))
    assert count_frames(path) == 9
    fast, slow = probe_video(path), probe_video(path, decode=True)
    assert fast == slow
    assert fast["frames"] == 9 and (fast["width"], fast["height"]) == (64, 48) and fast["fps"] == 24.0
    assert count_frames(tmp_path / "missing.mp4") is None


def test_gray_writer_gives_the_bytes_of_the_rgb_writer(tmp_path):
    import hashlib

    from app.export._render import depth_to_gray, depth_to_levels
    from app.export._video import VideoWriter, gray_to_luma

    lut = gray_to_luma(320)
    assert lut is not None and lut[0] == 16 and lut[255] == 235 and np.all(np.diff(lut.astype(int)) >= 0)
    yy, xx = np.mgrid[0:176, 0:320].astype(np.float32)
    frames = []
    for k in range(7):
        depth = 1.0 + 0.004 * (xx + 2 * yy + 9 * k)
        depth[(xx - 40 * k) ** 2 + (yy - 80) ** 2 < 400] = np.inf  # empty pixels
        frames.append(depth)
    a, b = tmp_path / "rgb.mp4", tmp_path / "gray.mp4"
    with VideoWriter(a, 320, 176, 24.0) as w:
        for d in frames:
            w.write(depth_to_gray(d, 1.0, 3.5))
    with VideoWriter(b, 320, 176, 24.0, gray=True) as w:
        assert w._luma is not None  # the yuv420p path, not the RGB fallback
        for d in frames:
            w.write(depth_to_levels(d, 1.0, 3.5))
    assert hashlib.sha1(a.read_bytes()).digest() == hashlib.sha1(b.read_bytes()).digest()


def test_background_writer_gives_the_same_file_and_reports_encoder_errors(tmp_path):
    from app.export._video import VideoWriter

    frames = [np.full((48, 64, 3), 25 * k, np.uint8) for k in range(10)]
    a, b = tmp_path / "fg.mp4", tmp_path / "bg.mp4"
    with VideoWriter(a, 64, 48, 24.0, background=False) as w:
        for f in frames:
            w.write(f)
    with VideoWriter(b, 64, 48, 24.0) as w:
        assert w._thread is not None  # frames go to ffmpeg from the writer's own thread
        for f in frames:
            w.write(f)
    assert a.read_bytes() == b.read_bytes()

    w = VideoWriter(tmp_path / "broken.mp4", 64, 48, 24.0)

    def fail(frame):
        raise OSError("encoder went away")

    w._send = fail  # what a dead ffmpeg pipe does to the writer thread
    w.write(frames[0])
    with pytest.raises(OSError, match="encoder went away"):
        for f in frames:  # the next writes (or close) raise the thread's error
            w.write(f)
        w.close()
    w.close()


def test_control_preset_comes_nearer_the_frames_than_the_default(tmp_path):
    """The conditioning videos' preset (ultrafast) against the default (veryfast) at the same CRF,
    on flat synthetic frames like the tracking video's: decoded, nearer the frames written."""
    from app.export._video import CONTROL_PRESET, PRESET, VideoWriter, read_video

    yy, xx = np.mgrid[0:176, 0:320]
    frames = []
    for k in range(9):
        f = np.full((176, 320, 3), 30, np.uint8)
        for j, col in enumerate(((230, 60, 40), (40, 200, 90), (60, 90, 240))):
            disc = (xx - 60 - 90 * j - 6 * k) ** 2 + (yy - 60 - 20 * j - 3 * k) ** 2 < 500
            f[disc] = col
        frames.append(f)
    err = {}
    for preset in (CONTROL_PRESET, PRESET):
        path = tmp_path / f"{preset}.mp4"
        with VideoWriter(path, 320, 176, 24.0, preset=preset) as w:
            for f in frames:
                w.write(f)
        got = np.stack(list(read_video(path))).astype(np.float64)
        err[preset] = float(np.mean((got - np.stack(frames)) ** 2))
        assert (b"cabac=0 " in path.read_bytes()) == (preset == "ultrafast")
    assert CONTROL_PRESET == "ultrafast" and PRESET == "veryfast"
    print(f"mean squared error of the decoded frames: {err}")
    assert err[CONTROL_PRESET] <= err[PRESET], err
