"""H.264 / yuv420p mp4 writing and reading through imageio-ffmpeg's bundled ffmpeg."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

#: x264 constant rate factor (lower: better; 18 is visually near-lossless) and speed preset.
CRF = 18
PRESET = "veryfast"


class VideoWriter:
    """Write RGB frames (H, W, 3) uint8 to an mp4 file: libx264, yuv420p, constant frame rate.

    Use as a context manager; the file is complete after the block exits without error.
    """

    def __init__(self, path: str | Path, width: int, height: int, fps: float) -> None:
        import imageio_ffmpeg

        self.size = (int(width), int(height))
        self._gen = imageio_ffmpeg.write_frames(
            str(path),
            self.size,
            fps=float(fps),
            codec="libx264",
            pix_fmt_in="rgb24",
            pix_fmt_out="yuv420p",
            quality=None,
            macro_block_size=16,
            ffmpeg_log_level="error",
            output_params=["-crf", str(CRF), "-preset", PRESET, "-movflags", "+faststart"],
        )
        self._gen.send(None)
        self.frames = 0

    def write(self, rgb: np.ndarray) -> None:
        h, w = rgb.shape[:2]
        if (w, h) != self.size or rgb.dtype != np.uint8:
            raise ValueError(
                f"frame must be {self.size[1]}x{self.size[0]}x3 uint8, got {rgb.shape} {rgb.dtype}"
            )
        self._gen.send(np.ascontiguousarray(rgb))
        self.frames += 1

    def close(self) -> None:
        self._gen.close()

    def __enter__(self) -> VideoWriter:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close()


def probe_video(path: str | Path) -> dict[str, Any]:
    """Read a video back: {frames, fps, width, height, codec, pix_fmt} (frames counted by decoding)."""
    import imageio_ffmpeg

    gen = imageio_ffmpeg.read_frames(str(path))
    try:
        meta = next(gen)
        n = sum(1 for _ in gen)
    finally:
        gen.close()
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
