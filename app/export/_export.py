"""`export(...)`: conditioning videos, Rerun recording, PLY sequence and USD point cache from a
rollout folder."""

from __future__ import annotations

import colorsys
import time
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from app.io import atomic_path, write_json_atomic

from ._camera import Camera, camera_from_scene, default_camera
from ._render import SPLAT_FRACTION, SplatRenderer, depth_range, depth_to_levels, tracking_colors
from ._trajectory import (
    Trajectory,
    estimate_spacing,
    load_trajectory,
    output_times,
    sample_indices,
)

#: Defaults of the video model (Wan2.2-Fun-5B-Control): 121 frames at 24 fps, 1280 x 704.
DEFAULT_FRAMES = 121
DEFAULT_FPS = 24.0
DEFAULT_SIZE = (1280, 704)
RENDERS = ("both", "tracking", "depth")
MAX_SIDE = 8192


def depth_video_path(video: str | Path) -> Path:
    """Where the depth video goes beside a tracking video: F.mp4 -> F_depth.mp4."""
    video = Path(video)
    return video.with_name(video.stem + "_depth" + (video.suffix or ".mp4"))


def check_video_settings(
    frames: int, fps: float, size: tuple[int, int], render: str, where: str = "command line"
) -> None:
    """Raise InputError unless frames = 4k+1 (>= 5), size a multiple of 16, fps > 0."""
    from engine.yamlio import InputError, Problem

    probs = []
    if isinstance(frames, bool) or not isinstance(frames, int | np.integer) or frames < 5 or (frames - 1) % 4:
        probs.append(
            Problem(where, None, "--frames", f"must be 4k+1 and >= 5 (e.g. 49, 81, 121), got {frames!r}")
        )
    if not (isinstance(fps, int | float) and np.isfinite(fps) and fps > 0):
        probs.append(Problem(where, None, "--fps", f"must be a number > 0, got {fps!r}"))
    try:
        w, h = (int(size[0]), int(size[1]))
        ok = w == size[0] and h == size[1] and w > 0 and h > 0
    except (TypeError, ValueError, IndexError):
        ok, w, h = False, 0, 0
    if not ok or w % 16 or h % 16 or max(w, h) > MAX_SIDE:
        probs.append(
            Problem(
                where,
                None,
                "--size",
                f"must be WIDTHxHEIGHT, both multiples of 16 and <= {MAX_SIDE} (e.g. 1280x704), got {size!r}",
            )
        )
    if render not in RENDERS:
        probs.append(Problem(where, None, "--render", f"must be one of {', '.join(RENDERS)}, got {render!r}"))
    if probs:
        raise InputError(probs)


def part_palette(n: int) -> np.ndarray:
    """(n, 3) uint8 distinct colours (golden-ratio hues), the same for the rrd, PLY and viewer."""
    out = np.empty((max(n, 1), 3), dtype=np.uint8)
    for i in range(max(n, 1)):
        r, g, b = colorsys.hsv_to_rgb((0.08 + 0.618034 * i) % 1.0, 0.65, 0.95)
        out[i] = (round(255 * r), round(255 * g), round(255 * b))
    return out[:n] if n else out[:0]


def _resolve_scene(traj: Trajectory, scene_path: str | Path | None) -> Path | None:
    cand = scene_path if scene_path is not None else traj.report.get("scene")
    if not cand:
        return None
    p = Path(cand)
    if p.is_absolute() or p.exists() or traj.folder is None:
        return p
    q = traj.folder / p
    return q if q.exists() else p


def choose_camera(
    traj: Trajectory, scene_path: str | Path | None, width: int, height: int
) -> tuple[Camera, str]:
    """The scene's camera block when it has one, else a default framing of every frame's box."""
    scene = _resolve_scene(traj, scene_path)
    if scene is not None:
        if scene.exists():
            cam = camera_from_scene(scene)
            if cam is not None:
                return cam, f"scene camera ({scene})"
        elif scene_path is not None:
            from engine.yamlio import InputError, Problem

            raise InputError([Problem(str(scene), None, "", "scene file not found")])
        else:
            warnings.warn(
                f"scene {scene} from report.json not found; using the default framing", stacklevel=3
            )
    x = traj.positions.reshape(-1, 3)
    x = x[np.all(np.isfinite(x), axis=1)]
    lo, hi = (x.min(axis=0), x.max(axis=0)) if len(x) else (np.zeros(3), np.ones(3))
    return default_camera(lo, hi, width, height), "default framing of the rollout's bounding box"


#: Freed memory glibc's malloc keeps for reuse during an export (see keep_freed_memory).
MALLOC_KEEP_BYTES = 256 << 20
#: Blocks up to this size come from malloc's heap, not from mappings of their own.
MALLOC_HEAP_BLOCK_BYTES = 32 << 20


def keep_freed_memory() -> bool:
    """Have glibc's malloc keep the frames' memory between frames: a frame's arrays (several MB
    each at 1280 x 704) are over malloc's mmap threshold, so each came as fresh pages that the
    system faulted in and zeroed again and went back to it when freed, about a third of a
    frame's render time. Blocks up to MALLOC_HEAP_BLOCK_BYTES come from the heap instead, and up
    to MALLOC_KEEP_BYTES of freed memory stay with it (mallopt's M_MMAP_THRESHOLD and
    M_TRIM_THRESHOLD, for the rest of the process). Returns whether it took effect (False where
    the C library is not glibc)."""
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return False
    m_trim_threshold, m_mmap_threshold = -1, -3
    ok = mallopt(m_mmap_threshold, MALLOC_HEAP_BLOCK_BYTES) == 1
    return bool(mallopt(m_trim_threshold, MALLOC_KEEP_BYTES) == 1 and ok)


def render_videos(
    traj: Trajectory,
    video: Path,
    depth_video: Path | None,
    frames: int,
    fps: float,
    size: tuple[int, int],
    camera: Camera,
    spacing: float,
    stretch: bool = False,
    tracking: bool = True,
    progress: Callable[[int, int], None] | None = None,
    trajectory_video: Path | None = None,
) -> dict[str, Any]:
    """Render and encode the tracking video to `video` (when tracking), the depth video to
    `depth_video` and the Wan-Fun trajectory video (white Gaussian blobs on black at tracked
    surface particles, see `_blobs`) to `trajectory_video` (each when given), in one pass.
    Writes are atomic. Returns timings, the depth range and the tracked points."""
    from ._blobs import TrajectoryDrawer, blob_radius_px, pick_track_points, visible_points
    from ._video import CONTROL_PRESET, VideoWriter

    keep_freed_memory()
    W, H = size
    if stretch:
        t_out = traj.times[0] + np.linspace(0.0, traj.duration, frames)
    else:
        t_out = traj.times[0] + output_times(frames, fps)
    i0, i1, w = sample_indices(traj.times, t_out)
    valid0 = np.all(np.isfinite(traj.positions[0]), axis=1)
    lo = traj.positions[0][valid0].min(axis=0) if valid0.any() else np.zeros(3)
    hi = traj.positions[0][valid0].max(axis=0) if valid0.any() else np.ones(3)
    colors = tracking_colors(traj.positions[0], lo, hi)
    renderer = SplatRenderer(camera, W, H, SPLAT_FRACTION * spacing)

    def frame_positions(k: int) -> np.ndarray:
        a, b = traj.positions[i0[k]], traj.positions[i1[k]]
        return a + np.float32(w[k]) * (b - a)

    def frame_key(k: int) -> tuple[int, int, float]:
        """Frames with the same key show the same instant (the same positions)."""
        return (int(i0[k]), int(i1[k]), round(float(w[k]), 9))

    pre: dict[tuple[int, int, float], tuple[np.ndarray, np.ndarray]] = {}  # renders made early

    drawer = None
    if trajectory_video is not None:
        # tracked points: well spread among the surface particles seen in the first frame
        x_first = frame_positions(0)
        depth_first = renderer.render(x_first, colors)[1]
        cand = np.nonzero(traj.surface & np.all(np.isfinite(x_first), axis=1))[0]
        if cand.size == 0:
            cand = np.nonzero(np.all(np.isfinite(x_first), axis=1))[0]
        u0, v0, seen = visible_points(camera, x_first[cand], depth_first, spacing)
        uv = np.stack([u0[seen], v0[seen]], axis=1)
        track = pick_track_points(uv, cand[seen], 2.0 * blob_radius_px(W, H))
        drawer = TrajectoryDrawer(camera, W, H, track, spacing)
    visible_frames = np.zeros(0, dtype=np.int64) if drawer is None else np.zeros(len(drawer.track), np.int64)

    near = far = 0.0
    if depth_video is not None:
        # One near/far range for the whole video (no flicker), from the visible surfaces of a
        # few frames spread over it.
        ks = np.unique(np.linspace(0, frames - 1, 6).round().astype(int))
        zs = []
        for k in ks:
            img = renderer.render(frame_positions(k), colors)
            pre[frame_key(int(k))] = img  # drawn again below: kept instead
            d = img[1]
            zs.append(d[np.isfinite(d)][::7])
        near, far = depth_range(np.concatenate(zs))

    t_render = t_encode = 0.0
    with (
        atomic_path(video) if tracking else _Null() as tv,
        atomic_path(depth_video) if depth_video is not None else _Null() as dv,
        atomic_path(trajectory_video) if trajectory_video is not None else _Null() as jv,
    ):
        cp = CONTROL_PRESET
        wt = VideoWriter(tv, W, H, fps, preset=cp) if tv is not None else None
        wd = VideoWriter(dv, W, H, fps, gray=True, preset=cp) if dv is not None else None
        wj = VideoWriter(jv, W, H, fps, preset=cp) if jv is not None else None
        try:
            last_key = None
            for k in range(frames):
                t0 = time.perf_counter()
                # a frame that shows the same instant as the previous one (the held last frame of a
                # shorter rollout) reuses its images
                key = frame_key(k)
                if key != last_key:
                    xk = frame_positions(k)
                    rgb, depth = pre.pop(key) if key in pre else renderer.render(xk, colors)
                    gray = depth_to_levels(depth, near, far) if wd is not None else None
                    if drawer is not None:
                        blobs, vis = drawer.draw(xk, depth)
                    last_key = key
                t1 = time.perf_counter()
                if wt is not None:
                    wt.write(rgb)
                if wd is not None and gray is not None:
                    wd.write(gray)
                if wj is not None and drawer is not None:
                    wj.write(blobs)
                    visible_frames += vis
                t2 = time.perf_counter()
                t_render += t1 - t0
                t_encode += t2 - t1
                if progress is not None:
                    progress(k + 1, frames)
        finally:
            # the writers encode in threads of their own: closing waits for the last frames
            t0 = time.perf_counter()
            if wt is not None:
                wt.close()
            if wd is not None:
                wd.close()
            if wj is not None:
                wj.close()
            t_encode += time.perf_counter() - t0
    info: dict[str, Any] = {
        "render_s": t_render,
        "encode_s": t_encode,
        "depth_near": near,
        "depth_far": far,
        "source_times": [float(t_out[0]), float(t_out[-1])],
    }
    if drawer is not None:
        info["trajectory"] = {
            "points": int(len(drawer.track)),
            "particles": [int(i) for i in drawer.track],
            "radius_px": drawer.radius,
            "sigma_px": drawer.sigma,
            "visible_frames": [int(c) for c in visible_frames],
        }
    return info


def write_reference(
    traj: Trajectory, path: str | Path, camera: Camera, size: tuple[int, int], spacing: float, frame: int = 0
) -> dict[str, Any]:
    """Write the shaded render of stored frame `frame` seen by `camera` as a PNG (atomic).
    Returns {"path", "width", "height", "frame"}."""
    from ._reference import render_reference, write_png

    W, H = size
    rgb = render_reference(
        traj.positions[frame], traj.part, part_palette(len(traj.part_names)), camera, W, H, spacing
    )
    write_png(path, rgb)
    return {"path": str(path), "width": W, "height": H, "frame": int(frame)}


class _Null:
    def __enter__(self) -> None:
        return None

    def __exit__(self, *exc) -> None:
        return None


def export(
    rollout_dir: str | Path,
    video: str | Path | None = None,
    rrd: str | Path | None = None,
    ply: str | Path | None = None,
    frames: int = DEFAULT_FRAMES,
    fps: float = DEFAULT_FPS,
    size: tuple[int, int] = DEFAULT_SIZE,
    render: str = "both",
    scene_path: str | Path | None = None,
    stretch: bool = False,
    progress: Callable[[int, int], None] | None = None,
    usd: str | Path | None = None,
    trajectory: str | Path | None = None,
    reference_image: str | Path | None = None,
    wan_fun: str | Path | None = None,
    prompt: str | None = None,
) -> dict[str, Any]:
    """Export a rollout folder (trajectory.npz + report.json).

    video: tracking video path (mp4). With render="both" (default) the depth video goes beside
    it as F_depth.mp4; render="depth" writes the depth video to `video` itself; "tracking"
    writes only the tracking video. rrd: Rerun recording path. ply: folder for the PLY sequence.
    usd: USD point cache (.usd/.usdc binary, .usda text; InputError for another suffix).
    trajectory: Wan-Fun trajectory control video (white Gaussian blobs on black at tracked
    surface particles). reference_image: PNG, a shaded render of frame 0 from the export camera.
    wan_fun: folder with what VideoX-Fun's Wan2.2-Fun-5B-Control script and ComfyUI's Wan 2.2
    Fun Control nodes read (the three control videos, reference.png, prompt.txt, settings and a
    README, see `_wanfun`); prompt: its prompt (default: drafted from the scene's prompts).
    With no output given, the videos go to DIR/control.mp4 and DIR/control_depth.mp4.
    Video frame k shows the rollout at t = k / fps (linear interpolation of positions; past the
    end of a shorter rollout the last frame is held, with a warning); stretch=True instead spreads
    the whole rollout over the frames. Frames must be 4k+1, sizes multiples of 16 (InputError
    otherwise). The camera is the scene's `camera` block (scene_path, or report.json's "scene"),
    else a default framing. Returns a summary dict (also written to DIR/export.json).
    """
    check_video_settings(frames, fps, tuple(size), render)  # type: ignore[arg-type]
    if usd is not None:
        from ._usd import check_usd_path

        check_usd_path(usd)
    size = (int(size[0]), int(size[1]))
    t_start = time.perf_counter()
    traj = load_trajectory(rollout_dir)
    folder = traj.folder or Path(rollout_dir)
    outputs = (video, rrd, ply, usd, trajectory, reference_image, wan_fun)
    if all(o is None for o in outputs):
        video = folder / "control.mp4"
    summary: dict[str, Any] = {
        "rollout": str(folder),
        "particles": traj.n,
        "rollout_frames": traj.n_frames,
        "rollout_duration_s": traj.duration,
        "warnings": [],
    }
    spacing = estimate_spacing(traj)
    summary["spacing"] = spacing

    def warn(msg: str) -> None:
        summary["warnings"].append(msg)
        warnings.warn(msg, stacklevel=3)

    if not np.all(np.isfinite(traj.positions)):
        warn("trajectory has non-finite positions; those particles are not drawn")

    if trajectory is not None and Path(trajectory).suffix.lower() != ".mp4":
        from engine.yamlio import InputError, Problem

        raise InputError(
            [Problem("command line", None, "--trajectory", f"must end in .mp4, got {str(trajectory)!r}")]
        )
    if reference_image is not None and Path(reference_image).suffix.lower() != ".png":
        from engine.yamlio import InputError, Problem

        raise InputError(
            [
                Problem(
                    "command line",
                    None,
                    "--reference-image",
                    f"must end in .png, got {str(reference_image)!r}",
                )
            ]
        )
    cam_cache: list[tuple[Camera, str]] = []

    def camera_info() -> tuple[Camera, str]:
        if not cam_cache:
            cam_cache.append(choose_camera(traj, scene_path, *size))
            cam, src = cam_cache[0]
            summary["camera"] = {
                "position": list(cam.position),
                "look_at": list(cam.look_at),
                "fov": cam.fov,
                "source": src,
            }
        return cam_cache[0]

    if video is not None or trajectory is not None or wan_fun is not None:
        need = (frames - 1) / float(fps)
        if not stretch and traj.duration + 1e-9 < need:
            warn(
                f"rollout lasts {traj.duration:.3g} s, shorter than the video's {need:.3g} s "
                f"({frames} frames at {fps:g} fps): the last frame is held for the rest "
                f"(simulate with sim.duration >= {need:.3g}, or pass --stretch)"
            )
    if video is not None or trajectory is not None:
        from ._video import probe_video

        video = Path(video) if video is not None else None
        traj_path = Path(trajectory) if trajectory is not None else None
        if video is None:
            tracking_path, depth_path = folder / "unused.mp4", None
        elif render == "both":
            tracking_path, depth_path = video, depth_video_path(video)
        elif render == "depth":
            tracking_path, depth_path = video, video
        else:
            tracking_path, depth_path = video, None
        camera, _ = camera_info()
        info = render_videos(
            traj,
            tracking_path,
            depth_path,
            frames,
            fps,
            size,
            camera,
            spacing,
            stretch=stretch,
            tracking=video is not None and render != "depth",
            progress=progress,
            trajectory_video=traj_path,
        )
        track_info = info.pop("trajectory", None)
        summary["render"] = info
        if video is not None and render != "depth":
            summary["video"] = {"path": str(tracking_path), **probe_video(tracking_path)}
        if depth_path is not None:
            summary["depth_video"] = {"path": str(depth_path), **probe_video(depth_path)}
        if traj_path is not None:
            summary["trajectory_video"] = {
                "path": str(traj_path),
                **probe_video(traj_path),
                **(track_info or {}),
            }
    if reference_image is not None:
        t0 = time.perf_counter()
        camera, _ = camera_info()
        summary["reference_image"] = write_reference(traj, reference_image, camera, size, spacing)
        summary["reference_image"]["wall_s"] = time.perf_counter() - t0
    if wan_fun is not None:
        from ._video import probe_video
        from ._wanfun import CONTROL_FILES, REFERENCE_FILE, scene_prompt, write_bundle_texts

        t0 = time.perf_counter()
        camera, _ = camera_info()
        wf = Path(wan_fun)
        wf.mkdir(parents=True, exist_ok=True)
        info = render_videos(
            traj,
            wf / CONTROL_FILES["tracking"],
            wf / CONTROL_FILES["depth"],
            frames,
            fps,
            size,
            camera,
            spacing,
            stretch=stretch,
            progress=progress,
            trajectory_video=wf / CONTROL_FILES["trajectory"],
        )
        write_reference(traj, wf / REFERENCE_FILE, camera, size, spacing)
        text = prompt if prompt else scene_prompt(_resolve_scene(traj, scene_path), traj.object_names)
        settings = write_bundle_texts(wf, text, frames, fps, size)
        summary["wan_fun"] = {
            "folder": str(wf),
            "settings": settings,
            "videos": {k: probe_video(wf / f) for k, f in CONTROL_FILES.items()},
            "trajectory_points": (info.get("trajectory") or {}).get("points", 0),
            "wall_s": time.perf_counter() - t0,
        }
    if rrd is not None:
        from ._rrd import write_rrd

        t0 = time.perf_counter()
        summary["rrd"] = write_rrd(traj, rrd, part_palette(len(traj.part_names)), spacing)
        summary["rrd"]["wall_s"] = time.perf_counter() - t0
    if ply is not None:
        from ._ply import write_ply_sequence

        t0 = time.perf_counter()
        summary["ply"] = write_ply_sequence(traj, ply, part_palette(len(traj.part_names)))
        summary["ply"]["wall_s"] = time.perf_counter() - t0
    if usd is not None:
        from ._usd import write_usd

        t0 = time.perf_counter()
        summary["usd"] = write_usd(traj, usd, part_palette(len(traj.part_names)), spacing)
        summary["usd"]["wall_s"] = time.perf_counter() - t0
    summary["wall_s"] = time.perf_counter() - t_start
    try:
        write_json_atomic(folder / "export.json", summary)
    except OSError:
        pass  # a read-only rollout folder still exports
    return summary
