"""Reading a contextual video (a file or a folder of images) and sub-sampling it by motion.

The whole input is checked and decoded before anything uses it, so a missing, unreadable,
truncated, empty or over-long video is an error that leaves the memory unchanged. Frames
are kept when the image has moved enough since the last kept frame (median sparse optical
flow at a small resolution), not at a fixed stride: a pause costs nothing, a fast turn
keeps every frame it needs for tracking.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ranger.envs.base import Frame

VIDEO_SUFFIXES = (".mp4", ".avi", ".mov", ".mkv", ".m4v")
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp")


class VideoError(ValueError):
    """The video cannot be used (the message says why)."""


@dataclass(frozen=True)
class VideoConfig:
    """Limits and sub-sampling.

    Attributes:
        max_frames: more frames than this (read from the file) is an error.
        max_duration_s: a longer video is an error.
        image_folder_fps: the frame rate assumed for a folder of images.
        motion_px: keep a frame once the 80th percentile of the optical flow since the last
            kept one reaches this many pixels at analysis_width_px (about 3 degrees of turn at
            the default).
        analysis_width_px: resolution of the motion measurement.
        max_gap_s: keep a frame at least this often, however little moved (slow drift
            adds up and tracking needs overlap).
        truncation_tolerance: fewer decoded frames than this share of what the container
            announces means the file is truncated.
    """

    max_frames: int = 3000
    max_duration_s: float = 300.0
    image_folder_fps: float = 10.0
    motion_px: float = 6.0
    analysis_width_px: int = 160
    max_gap_s: float = 0.5
    truncation_tolerance: float = 0.9

    def __post_init__(self) -> None:
        if self.max_frames < 1 or self.max_duration_s <= 0:
            raise ValueError(
                f"the caps must be positive, got {self.max_frames} frames, {self.max_duration_s} s"
            )
        if self.image_folder_fps <= 0 or self.max_gap_s <= 0 or self.motion_px <= 0:
            raise ValueError("image_folder_fps, max_gap_s and motion_px must be > 0")
        if self.analysis_width_px < 16 or not 0 < self.truncation_tolerance <= 1:
            raise ValueError("analysis_width_px must be >= 16, truncation_tolerance in (0, 1]")


def _image_files(folder: Path) -> list[Path]:
    try:
        return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
    except OSError as err:  # no permission to list it, or it went away meanwhile
        raise VideoError(
            f"{folder.name}: the folder cannot be read ({err.strerror or err})"
        ) from None


def _decode_file(path: Path, cfg: VideoConfig) -> tuple[Iterator[np.ndarray], float, int]:
    cap = cv2.VideoCapture(str(path))
    if not cap.isOpened():
        raise VideoError(f"{path.name}: cannot be opened as a video (unreadable or truncated)")
    fps = float(cap.get(cv2.CAP_PROP_FPS) or 0.0)
    if not 0.5 <= fps <= 240.0:
        cap.release()
        raise VideoError(f"{path.name}: implausible frame rate {fps:g} fps")
    announced = int(cap.get(cv2.CAP_PROP_FRAME_COUNT) or 0)
    if announced > cfg.max_frames:
        cap.release()
        raise VideoError(f"{path.name}: {announced} frames; at most {cfg.max_frames} are accepted")
    if announced / fps > cfg.max_duration_s:
        cap.release()
        raise VideoError(
            f"{path.name}: {announced / fps:.0f} s long; at most {cfg.max_duration_s:.0f} s are accepted"
        )

    def frames() -> Iterator[np.ndarray]:
        try:
            while True:
                ok, bgr = cap.read()
                if not ok:
                    return
                yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
        finally:
            cap.release()

    return frames(), fps, announced


def _decode_folder(folder: Path, cfg: VideoConfig) -> tuple[Iterator[np.ndarray], float, int]:
    files = _image_files(folder)
    if len(files) > cfg.max_frames:
        raise VideoError(
            f"{folder.name}: {len(files)} images; at most {cfg.max_frames} are accepted"
        )
    if len(files) / cfg.image_folder_fps > cfg.max_duration_s:
        raise VideoError(
            f"{folder.name}: {len(files)} images at {cfg.image_folder_fps:g} fps is over {cfg.max_duration_s:.0f} s"
        )

    def frames() -> Iterator[np.ndarray]:
        for f in files:
            bgr = cv2.imread(str(f), cv2.IMREAD_COLOR)
            if bgr is None:
                raise VideoError(f"{folder.name}/{f.name}: not a readable image")
            yield cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)

    return frames(), cfg.image_folder_fps, len(files)


class MotionSelector:
    """Keeps a frame when the optical flow since the last kept frame reaches
    motion_px (or tracking the flow fails: the view changed a lot), or max_gap frames
    passed."""

    def __init__(self, motion_px: float, width_px: int, max_gap: int) -> None:
        self._motion_px = motion_px
        self._width = width_px
        self._max_gap = max(1, max_gap)
        self._ref: np.ndarray | None = None
        self._ref_pts: np.ndarray | None = None
        self._since = 0

    def _small(self, rgb: np.ndarray) -> np.ndarray:
        h, w = rgb.shape[:2]
        size = (self._width, max(1, round(h * self._width / w)))
        return cv2.resize(cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), size, interpolation=cv2.INTER_AREA)

    def _keep(self, small: np.ndarray) -> bool:
        self._ref = small
        self._ref_pts = cv2.goodFeaturesToTrack(small, 150, 0.01, 4)
        self._since = 0
        return True

    def __call__(self, rgb: np.ndarray) -> bool:
        small = self._small(rgb)
        if self._ref is None:
            return self._keep(small)
        self._since += 1
        pts = self._ref_pts
        if self._since >= self._max_gap or pts is None or len(pts) < 10:
            return self._keep(small)
        nxt, status, _err = cv2.calcOpticalFlowPyrLK(self._ref, small, pts, None)
        ok = status.ravel() == 1
        if ok.sum() < 0.5 * len(pts):
            return self._keep(small)
        flow = np.linalg.norm((nxt - pts).reshape(-1, 2)[ok], axis=1)
        # the upper quantile: walking forward barely moves the middle of the image
        if float(np.percentile(flow, 80)) >= self._motion_px:
            return self._keep(small)
        return False


class VideoStream:
    """An opened video: iterating yields the frames kept by motion (Frame.index is the
    frame's index in the file, timestamp_s its time), decoding as it goes so that a long
    video never sits in memory. Errors found while decoding (truncation, a frame of another
    size, the caps) are raised from the iteration, after the last good frame."""

    def __init__(
        self,
        source: Path,
        decoded: Iterator[np.ndarray],
        fps: float,
        announced: int,
        config: VideoConfig,
    ) -> None:
        self.source = source
        self.fps = fps
        #: frames the container announces (0 when it does not say)
        self.announced = announced
        #: frames decoded so far
        self.frames_read = 0
        self.frames_kept = 0
        self._decoded = decoded
        self._cfg = config
        self._used = False

    @property
    def duration_s(self) -> float:
        return self.frames_read / self.fps

    def __iter__(self) -> Iterator[Frame]:
        if self._used:
            raise RuntimeError("a VideoStream can be iterated once")
        self._used = True
        cfg, name = self._cfg, self.source.name
        select = MotionSelector(
            cfg.motion_px, cfg.analysis_width_px, round(cfg.max_gap_s * self.fps)
        )
        size: tuple[int, int] | None = None
        held: Frame | None = None  # the newest frame not kept (yielded last if it is the end)
        n = 0
        for rgb in self._decoded:
            if n >= cfg.max_frames or n / self.fps > cfg.max_duration_s:
                raise VideoError(
                    f"{name}: longer than {cfg.max_frames} frames / {cfg.max_duration_s:.0f} s"
                )
            if size is None:
                size = (rgb.shape[1], rgb.shape[0])
            elif (rgb.shape[1], rgb.shape[0]) != size:
                raise VideoError(
                    f"{name}: frame {n} is {rgb.shape[1]}x{rgb.shape[0]}, the first was {size[0]}x{size[1]}"
                )
            frame = Frame(rgb, n / self.fps, n)
            n += 1
            self.frames_read = n
            if select(rgb):
                held = None
                self.frames_kept += 1
                yield frame
            else:
                held = frame
        if n == 0:
            raise VideoError(f"{name}: no frames could be decoded")
        if self.announced > 0 and n < cfg.truncation_tolerance * self.announced:
            raise VideoError(
                f"{name}: truncated: the file announces {self.announced} frames, only {n} could be decoded"
            )
        if held is not None:
            # the end of the video is where a robot is most likely to start
            self.frames_kept += 1
            yield held


def open_video(path: Path | str, config: VideoConfig | None = None) -> VideoStream:
    """Open a video file (MP4 / AVI / MOV / MKV through OpenCV) or a folder of images
    (sorted by name). Raises VideoError at once for a missing path, a file that is not a
    video or cannot be opened, an implausible frame rate, or a container / folder over the
    frame or duration cap; the rest is checked while iterating."""
    cfg = config or VideoConfig()
    p = Path(path)
    if not p.exists():
        raise VideoError(f"{p}: no such file or folder")
    if p.is_dir():
        decoded, fps, announced = _decode_folder(p, cfg)
        if announced == 0:
            raise VideoError(f"{p.name}: the folder holds no images ({', '.join(IMAGE_SUFFIXES)})")
    elif p.suffix.lower() in VIDEO_SUFFIXES:
        decoded, fps, announced = _decode_file(p, cfg)
    else:
        raise VideoError(
            f"{p.name}: not a video ({', '.join(VIDEO_SUFFIXES)}) or a folder of images"
        )
    return VideoStream(p, decoded, fps, announced, cfg)
