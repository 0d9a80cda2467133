"""Previewing a contextual video: the RGB geometry and the perception run over it into a
prior map (in the video's frame), which the navigator then attaches to its live map.

The video is mapped by a navigator of its own (same configuration, a camera that never
moves), so the video's map is made exactly as the robot's is; nothing of the live map is
touched until the whole video has been read without error.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.context.attach import AttachReport
from ranger.context.place import PlaceEntry, PlaceIndex
from ranger.context.prior import PriorMap
from ranger.context.video import VideoError, VideoStream
from ranger.envs.base import Action, Frame
from ranger.geometry.base import GeometryBackend
from ranger.navigator import Navigator
from ranger.perception.base import Perception


@runtime_checkable
class VideoGeometry(Protocol):
    """A geometry backend that can make a fresh one of its kind for a video's camera."""

    def for_video(
        self, intrinsics: CameraIntrinsics, camera_height_m: float, pitch_rad: float
    ) -> GeometryBackend: ...


class PreviewCancelled(Exception):
    """The preview was cancelled; nothing was added."""


@dataclass(frozen=True)
class PreviewResult:
    """What a preview gave and whether it attached (see PriorMap and AttachReport)."""

    prior: PriorMap
    attach: AttachReport
    warnings: tuple[str, ...]


class _VideoCamera:
    """The Environment of the navigator that maps a video: it never moves."""

    def __init__(self, intrinsics: CameraIntrinsics, camera_height_m: float) -> None:
        self._intr = intrinsics
        self._h = camera_height_m

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intr

    @property
    def camera_height_m(self) -> float:
        return self._h

    def observe(self) -> Frame:
        raise RuntimeError("a video is mapped frame by frame through Navigator.ingest")

    def act(self, action: Action) -> None:
        raise RuntimeError("a video camera cannot move")


def video_intrinsics(
    camera: CameraIntrinsics, width: int, height: int, hfov_deg: float | None
) -> CameraIntrinsics:
    """The video camera: from hfov_deg if given, else the robot's camera (scaled to the
    video's size when only the resolution differs)."""
    if hfov_deg is not None:
        return CameraIntrinsics.from_hfov(width, height, hfov_deg)
    if (width, height) == (camera.width, camera.height):
        return camera
    if abs(width / height - camera.width / camera.height) > 0.01:
        raise VideoError(
            f"the video is {width}x{height}, the robot's camera {camera.width}x{camera.height} "
            "(another aspect ratio): give the video's horizontal field of view (hfov_deg)"
        )
    return camera.scaled(width, height)


def build_prior(
    navigator: Navigator,
    video: VideoStream,
    frames: Iterable[Frame] | None = None,
    geometry: GeometryBackend | None = None,
    perception: Perception | None = None,
    camera_height_m: float | None = None,
    pitch_deg: float = 0.0,
    hfov_deg: float | None = None,
    progress: Callable[[int, int], None] | None = None,
    cancel: threading.Event | None = None,
) -> PriorMap:
    """Map a video into a prior map.

    Args:
        navigator: the live navigator (its configuration and perception are used; its maps
            are not touched).
        video: the opened video; frames: its frames through a wrapper (e.g. the simulator's
            playback, which syncs its semantic sensor), default the video itself.
        geometry: the video's geometry; default a fresh one of the navigator's kind
            (VideoGeometry), for a camera level at pitch_deg and camera_height_m high
            (default the robot's).
        perception: default the navigator's detector, segmenter, embedder and floor
            segmenter.
        progress: progress(frames_read, frames_announced) after each processed frame.
    """
    t0 = time.perf_counter()
    h = navigator.env.camera_height_m if camera_height_m is None else camera_height_m
    if not 0.05 <= h <= 3.0:
        raise VideoError(f"camera_height_m must be within 0.05..3 m, got {h}")
    if not -60.0 <= pitch_deg <= 60.0:
        raise VideoError(f"pitch_deg must be within -60..60, got {pitch_deg}")
    if perception is None:
        perception = Perception(
            navigator.detector, navigator.segmenter, navigator.embedder, navigator.floor
        )
    nav: Navigator | None = None
    depthless: PlaceIndex | None = None
    for frame in frames if frames is not None else video:
        if cancel is not None and cancel.is_set():
            raise PreviewCancelled(f"{video.source.name}: preview cancelled")
        if nav is None:
            intr = video_intrinsics(navigator.intrinsics, frame.width, frame.height, hfov_deg)
            geo = geometry
            if geo is None:
                if not isinstance(navigator.geometry, VideoGeometry):
                    raise VideoError(
                        "this navigator's geometry needs depth and pose for every frame, which a "
                        "video does not have; use an RGB preset (or pass the video's geometry)"
                    )
                geo = navigator.geometry.for_video(intr, h, math.radians(pitch_deg))
            # the video's navigator only maps, but it is built from the robot's config, and an
            # oracle planner refuses to be built without its truth
            nav = Navigator.with_perception(
                _VideoCamera(intr, h),
                geo,
                perception,
                navigator.config,
                intr,
                goal_distance=navigator.planner.goal_distance,
            )
        est = nav.ingest(frame)
        if est.tracking_ok and est.point_map is None:
            depthless = depthless or PlaceIndex(nav.place_index.intrinsics, nav.config.place)
            pc = nav.config.place
            if not any(
                i.covers(est.T_world_cam, pc.video_spacing_m, pc.video_spacing_rad)
                for i in (nav.place_index, depthless)
            ):
                depthless.add(depthless.view(frame.rgb, est.T_world_cam, h))
        if progress is not None:
            progress(video.frames_read, video.announced)
    if nav is None or nav.grids is None:
        raise VideoError(f"{video.source.name}: no frames could be decoded")
    points = [kf.points_world for kf in nav.memory if len(kf.points_world)]
    if depthless is not None and points:
        # once the whole video is mapped: views after the turn give depth to it too
        index_views_without_depth(nav.place_index, depthless.entries, np.vstack(points))
    return PriorMap(
        str(video.source),
        nav.grids,
        tuple(nav.objects),
        tuple(nav.memory),
        nav.place_index,
        video.frames_read,
        video.frames_kept,
        video.duration_s,
        time.perf_counter() - t0,
        h,
        tuple(nav.trajectory),
    )


def index_views_without_depth(
    index: PlaceIndex, views: Iterable[PlaceEntry], points_world: np.ndarray
) -> int:
    """Add views tracked without depth (a turn in place has no baseline: yet a robot that
    starts near where the video turned sees what those views saw) to the index, each
    feature's 3D point taken from the map's points (N, 3, meters; PlaceIndex.with_points);
    a view that gets fewer than min_inliers is left out. Returns how many were added."""
    added = 0
    for e in views:
        filled = index.with_points(e, points_world)
        if np.isfinite(filled.points_world[:, 0]).sum() >= index.config.min_inliers:
            index.add(filled)
            added += 1
    return added


def attach_prior(navigator: Navigator, prior: PriorMap, look: bool = True) -> PreviewResult:
    """navigator.add_prior(prior), with warnings for the caller. With look, the live camera
    looks once first if it has not (looking does not move the robot), so a robot standing
    in the video's place attaches at once."""
    if look:
        navigator.look()
    report = navigator.add_prior(prior)
    warnings = []
    if not report.attached:
        warnings.append(
            "not attached yet: the robot's view does not match this video; it keeps trying as "
            "it moves (a video of another place never attaches and changes nothing)"
        )
    if not prior.keyframes:
        warnings.append("the video gave no keyframes (too little texture or motion)")
    return PreviewResult(prior, report, tuple(warnings))
