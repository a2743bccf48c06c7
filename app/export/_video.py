"""H.264 / yuv420p mp4 writing and reading through imageio-ffmpeg's bundled ffmpeg."""

from __future__ import annotations

import queue
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

#: x264 constant rate factor (lower: better; 18 is visually near-lossless) and speed preset.
CRF = 18
PRESET = "veryfast"
#: The preset of the conditioning videos (tracking, depth, trajectory): at the same CRF x264's
#: fastest preset spends more bits and comes nearer to lossless on these flat, synthetic frames
#: (the default demo: PSNR 59.4 / 64.1 dB against a lossless encoding for the tracking / depth
#: video, 51.3 / 55.1 dB with veryfast), and the export took 0.84 of the time.
CONTROL_PRESET = "ultrafast"


class VideoWriter:
    """Write RGB frames (H, W, 3) uint8 to an mp4 file: libx264, yuv420p, constant frame rate.

    ``gray=True``: frames are (H, W) uint8 grey levels (``write`` also takes (H, W, 3) with equal
    channels). They go to ffmpeg as yuv420p planes made with the table ffmpeg's own RGB -> YUV
    conversion gives grey (``gray_to_luma``), so the encoder sees the same input as for the
    grey RGB frames, at half the bytes and without the conversion per frame; where that table
    cannot be had, as RGB. A grey frame passed again as the same array object is taken to be
    unchanged (its planes are reused): pass a new array for new content.

    ``background=True`` (the default): frames go to ffmpeg from a thread of their own (a queue of
    QUEUE_FRAMES), so the caller renders the next frame while ffmpeg encodes the last; a frame
    array must not be changed once written. An encoder error is raised by the next ``write``
    or by ``close``.

    ``preset``: x264's speed preset (default PRESET; the export's control videos take
    CONTROL_PRESET).

    Use as a context manager; the file is complete after the block exits without error.
    """

    QUEUE_FRAMES = 8

    def __init__(
        self,
        path: str | Path,
        width: int,
        height: int,
        fps: float,
        gray: bool = False,
        background: bool = True,
        preset: str | None = None,
    ) -> None:
        import imageio_ffmpeg

        self.size = (int(width), int(height))
        even = not (self.size[0] % 2 or self.size[1] % 2)
        self._luma = gray_to_luma(self.size[0]) if gray and even else None
        if self._luma is not None:
            self._chroma = np.full(self.size[0] * self.size[1] // 2, 128, np.uint8)
        self.gray = gray
        self._last_in: np.ndarray | None = None
        self._last_out: np.ndarray | None = None
        self._gen = imageio_ffmpeg.write_frames(
            str(path),
            self.size,
            fps=float(fps),
            codec="libx264",
            pix_fmt_in="rgb24" if self._luma is None else "yuv420p",
            pix_fmt_out="yuv420p",
            quality=None,
            macro_block_size=16,
            ffmpeg_log_level="error",
            output_params=["-crf", str(CRF), "-preset", preset or PRESET, "-movflags", "+faststart"],
        )
        self._gen.send(None)
        self.frames = 0
        self._error: BaseException | None = None  # the writer thread's, raised once
        self._raised = False
        self._queue: queue.Queue | None = None
        self._thread: threading.Thread | None = None
        if background:
            self._queue = queue.Queue(self.QUEUE_FRAMES)
            self._thread = threading.Thread(target=self._drain, name="video-writer", daemon=True)
            self._thread.start()

    def _drain(self) -> None:
        q = self._queue
        assert q is not None
        while True:
            frame = q.get()
            if frame is None:
                return
            if self._error is None:
                try:
                    self._send(frame)
                except BaseException as e:  # noqa: BLE001  (raised in the caller's thread)
                    self._error = e

    def write(self, rgb: np.ndarray) -> None:
        h, w = rgb.shape[:2]
        ok_shape = (rgb.ndim == 3 and rgb.shape[2] == 3) or (self.gray and rgb.ndim == 2)
        if (w, h) != self.size or rgb.dtype != np.uint8 or not ok_shape:
            want = f"{self.size[1]}x{self.size[0]}" + ("" if self.gray else "x3")
            raise ValueError(f"frame must be {want} uint8, got {rgb.shape} {rgb.dtype}")
        self._raise()
        if self._queue is not None:
            self._queue.put(rgb)
        else:
            self._send(rgb)
        self.frames += 1

    def _raise(self) -> None:
        if self._error is not None and not self._raised:
            self._raised = True
            raise self._error

    def _send(self, rgb: np.ndarray) -> None:
        """Convert (grey planes) and hand one frame to ffmpeg."""
        if self.gray:
            g = rgb if rgb.ndim == 2 else rgb[..., 0]
            if self._luma is None:
                self._gen.send(np.ascontiguousarray(np.repeat(g[..., None], 3, axis=2)))
            else:
                if g is not self._last_in:  # a held frame is the same array again: same planes
                    self._last_in, self._last_out = g, np.concatenate([self._luma[g].ravel(), self._chroma])
                self._gen.send(self._last_out)
        else:
            self._gen.send(np.ascontiguousarray(rgb))

    def close(self) -> None:
        if self._thread is not None and self._queue is not None:
            self._queue.put(None)
            self._thread.join()
            self._thread = None
        self._gen.close()
        self._raise()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()


_LUMA: dict[int, np.ndarray | None] = {}


def gray_to_luma(width: int = 256) -> np.ndarray | None:
    """(256,) uint8: the Y value the bundled ffmpeg gives each grey level (r = g = b) when it turns
    rgb24 into yuv420p (chroma is then 128), read from ffmpeg itself on a two-row ramp of the
    video's width; None when ffmpeg gives no consistent answer."""
    import subprocess

    import imageio_ffmpeg

    w = max(2, int(width) + int(width) % 2)
    if w in _LUMA:
        return _LUMA[w]
    levels = (np.arange(2 * w) % 256).astype(np.uint8)
    ramp = np.repeat(levels[:, None], 3, axis=1)
    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-v", "error", "-f", "rawvideo", "-pix_fmt", "rgb24"]
    cmd += ["-s", f"{w}x2", "-i", "-", "-f", "rawvideo", "-pix_fmt", "yuv420p", "-"]
    lut: np.ndarray | None = None
    try:
        p = subprocess.run(cmd, input=ramp.tobytes(), capture_output=True, timeout=60, check=False)
        out = np.frombuffer(p.stdout, np.uint8)
        if p.returncode == 0 and out.size == 3 * w:
            y, uv = out[: 2 * w], out[2 * w :]
            table = np.full(256, -1, np.int64)
            np.maximum.at(table, levels, y.astype(np.int64))
            low = np.full(256, 999, np.int64)
            np.minimum.at(low, levels, y.astype(np.int64))
            if np.all(table >= 0) and np.array_equal(table, low) and np.all(uv == 128):
                lut = table.astype(np.uint8)
    except (OSError, subprocess.SubprocessError):
        lut = None
    _LUMA[w] = lut
    return lut


def _packet_scan(path: str | Path) -> tuple[int | None, dict[str, Any] | None]:
    """One ffmpeg run over the file's first video stream, copying packets without decoding them
    (``-c copy``): (frames counted, the stream header as imageio-ffmpeg parses it), None for what
    cannot be read."""
    import subprocess

    import imageio_ffmpeg

    cmd = [imageio_ffmpeg.get_ffmpeg_exe(), "-nostdin", "-hide_banner", "-i", str(path)]
    cmd += ["-map", "0:v:0", "-c", "copy", "-f", "null", "-"]
    try:
        p = subprocess.run(cmd, capture_output=True, timeout=120, check=False)
    except (OSError, subprocess.SubprocessError):
        return None, None
    if p.returncode != 0:
        return None, None
    text = p.stderr.decode(errors="ignore").replace("\r", "\n")
    meta = None
    try:
        from imageio_ffmpeg._parsing import parse_ffmpeg_header

        meta = parse_ffmpeg_header(text)
    except Exception:  # noqa: BLE001 (a private parser of another version: decode instead)
        meta = None
    n = None
    for line in reversed(text.splitlines()):
        i = line.find("frame=")
        if i >= 0:
            try:
                n = int(line[i + 6 :].split()[0])
            except (ValueError, IndexError):
                n = None
            break
    return n, meta


def count_frames(path: str | Path) -> int | None:
    """Frames of the first video stream, counted from its packets without decoding; None when
    ffmpeg's report cannot be read."""
    return _packet_scan(path)[0]


def probe_video(path: str | Path, decode: bool = False) -> dict[str, Any]:
    """Read a video back: {frames, fps, width, height, codec, pix_fmt}. Frames are counted from the
    stream's packets in one ffmpeg run that also reads the header; with ``decode=True``, or when
    that run gives no answer, by decoding every frame."""
    import imageio_ffmpeg

    n, meta = (None, None) if decode else _packet_scan(path)
    if n is None or not meta or "size" not in meta or "fps" not in meta:
        gen = imageio_ffmpeg.read_frames(str(path))
        try:
            meta = next(gen)
            n = sum(1 for _ in gen)
        finally:
            gen.close()
    assert meta is not None
    w, h = meta["size"]
    return {
        "frames": n,
        "fps": float(meta["fps"]),
        "width": int(w),
        "height": int(h),
        "codec": str(meta.get("codec", "")),
        "pix_fmt": str(meta.get("pix_fmt", "")),
    }


def read_video(path: str | Path) -> Iterator[np.ndarray]:
    """Decode a video to RGB frames (H, W, 3) uint8."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    try:
        meta = next(gen)
        w, h = meta["size"]
        for buf in gen:
            yield np.frombuffer(buf, dtype=np.uint8).reshape(h, w, 3)
    finally:
        gen.close()
