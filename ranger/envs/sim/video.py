"""Traversal videos: a human-like tour of a scene (the paper's "contextual videos").

The tour visits every room along shortest paths, looks around on entering each one, moves
smoothly (walking speed, limited turn rate, a little head bob) and is written as an MP4
with OpenCV, with the true camera pose of every frame in a JSON file beside it.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from ranger.camera import T_world_cam_from_agent
from ranger.envs.base import Frame
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.navgrid import NavGrid
from ranger.envs.sim.renderer import LabelOutput
from ranger.planning.fmm import descend

VIDEO_POSES_FORMAT = "ranger-video-poses"


@dataclass(frozen=True)
class TourConfig:
    """Tour pacing. Speeds in m/s and deg/s, durations in seconds, heights in meters."""

    fps: float = 10.0
    speed_m_s: float = 0.6
    turn_rate_deg_s: float = 60.0
    look_around: bool = True
    min_duration_s: float = 30.0
    max_duration_s: float = 90.0
    camera_height_m: float | None = None  # None: the agent's camera height
    pitch_deg: float = -8.0
    pitch_bob_deg: float = 2.0
    seed: int = 0


@dataclass(frozen=True)
class TourPose:
    t_s: float
    x_m: float
    y_m: float
    yaw_rad: float
    pitch_rad: float
    height_m: float

    def T_world_cam(self) -> np.ndarray:
        return T_world_cam_from_agent(
            self.x_m, self.y_m, self.yaw_rad, self.pitch_rad, self.height_m
        )


def _line_free(grid: NavGrid, a: np.ndarray, b: np.ndarray) -> bool:
    n = max(2, int(np.linalg.norm(b - a) / (grid.resolution_m / 2)))
    for s in np.linspace(0.0, 1.0, n):
        p = a + (b - a) * s
        if not grid.is_navigable(float(p[0]), float(p[1])):
            return False
    return True


def _smooth(grid: NavGrid, cells: list[tuple[int, int]]) -> list[np.ndarray]:
    pts = [np.array(grid.to_world(r, c), dtype=np.float64) for r, c in cells]
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and not _line_free(grid, pts[i], pts[j]):
            j -= 1
        out.append(pts[j])
        i = j
    return out


def _anchor(world: SimWorld, room_index: int) -> tuple[int, int] | None:
    """The navigable cell of a room closest to its centre."""
    grid = world.navgrid
    r = world.scene.rooms[room_index]
    rows, cols = np.nonzero(grid.navigable)
    xs, ys = grid.to_world(rows, cols)
    inside = (xs >= r.x_min) & (xs <= r.x_max) & (ys >= r.y_min) & (ys <= r.y_max)
    if not inside.any():
        return None
    cx, cy = r.center
    d = np.hypot(xs[inside] - cx, ys[inside] - cy)
    k = int(np.argmin(d))
    return int(rows[inside][k]), int(cols[inside][k])


def plan_tour(world: SimWorld, config: TourConfig = TourConfig()) -> list[TourPose]:
    """Camera poses of a tour through every reachable room."""
    rng = np.random.default_rng([config.seed, 0x544F5552])
    grid = world.navgrid
    dt = 1.0 / config.fps
    step = config.speed_m_s * dt
    turn_step = math.radians(config.turn_rate_deg_s) * dt
    height = (
        config.camera_height_m
        if config.camera_height_m is not None
        else world.config.agent.camera_height_m
    )
    anchors = {i: a for i in range(len(world.scene.rooms)) if (a := _anchor(world, i)) is not None}
    if not anchors:
        rows, cols = np.nonzero(grid.navigable)
        anchors = {0: (int(rows[0]), int(cols[0]))}
    todo = list(anchors)
    first = todo.pop(int(rng.integers(len(todo))))
    cur = anchors[first]
    x, y = (float(v) for v in grid.to_world(*cur))
    yaw = float(rng.uniform(-math.pi, math.pi))
    poses: list[TourPose] = []
    max_frames = int(config.max_duration_s * config.fps)

    def emit() -> None:
        t = len(poses) * dt
        pitch = math.radians(config.pitch_deg + config.pitch_bob_deg * math.sin(1.3 * t))
        poses.append(TourPose(t, x, y, yaw, pitch, height + 0.01 * math.sin(4.0 * t)))

    def turn_to(target: float) -> None:
        nonlocal yaw
        while len(poses) < max_frames:
            err = (target - yaw + math.pi) % (2 * math.pi) - math.pi
            if abs(err) <= turn_step:
                yaw = target
                emit()
                return
            yaw += math.copysign(turn_step, err)
            emit()

    def look_around() -> None:
        nonlocal yaw
        sign = 1.0 if rng.random() < 0.5 else -1.0
        for _ in range(int(2 * math.pi / turn_step)):
            if len(poses) >= max_frames:
                return
            yaw += sign * turn_step
            emit()

    emit()
    if config.look_around:
        look_around()
    while todo and len(poses) < max_frames:
        fields = {i: grid.geodesic_field(_cell_mask(grid, anchors[i])) for i in todo}
        nxt = min(todo, key=lambda i: fields[i][cur])
        todo.remove(nxt)
        if not math.isfinite(fields[nxt][cur]):
            continue
        waypoints = _smooth(grid, descend(fields[nxt], cur))
        for wp in waypoints[1:]:
            d = math.hypot(wp[0] - x, wp[1] - y)
            if d < 1e-6:
                continue
            turn_to(math.atan2(wp[1] - y, wp[0] - x))
            n = max(1, math.ceil(d / step))
            sx, sy = x, y
            for k in range(1, n + 1):
                if len(poses) >= max_frames:
                    break
                x, y = sx + (wp[0] - sx) * k / n, sy + (wp[1] - sy) * k / n
                emit()
        cur = anchors[nxt]
        if config.look_around:
            look_around()
    while len(poses) < int(config.min_duration_s * config.fps) and len(poses) < max_frames:
        look_around()
    return poses


def _cell_mask(grid: NavGrid, cell: tuple[int, int]) -> np.ndarray:
    m = np.zeros(grid.shape, dtype=bool)
    m[cell] = True
    return m


def write_tour_video(
    world: SimWorld,
    poses: list[TourPose],
    path: Path | str,
    fps: float = 10.0,
    progress: Callable[[int, int], None] | None = None,
) -> Path:
    """Render poses into an MP4 (mp4v) and write ``<name>.poses.json`` beside it.

    Writes to temporary files and renames them at the end, so an interrupted run leaves
    no truncated video behind. Returns the JSON path.
    """
    out = Path(path)
    if out.suffix.lower() not in (".mp4", ".avi"):
        raise ValueError(f"{out}: video must end in .mp4 or .avi")
    if not poses:
        raise ValueError("no poses to render")
    out.parent.mkdir(parents=True, exist_ok=True)
    intr = world.renderer.intrinsics
    fd, tmp = tempfile.mkstemp(dir=out.parent, prefix=f".{out.stem}.", suffix=out.suffix)
    os.close(fd)
    fourcc = cv2.VideoWriter.fourcc(*("mp4v" if out.suffix.lower() == ".mp4" else "MJPG"))
    tmp_json = out.with_name(f".{out.stem}.poses.json.tmp")
    writer = cv2.VideoWriter(tmp, fourcc, fps, (intr.width, intr.height))
    try:
        if not writer.isOpened():
            raise OSError(f"{out}: OpenCV could not open a video writer")
        for i, p in enumerate(poses):
            rgb = world.renderer.render(p.T_world_cam()).rgb
            writer.write(cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
            if progress is not None:
                progress(i + 1, len(poses))
        writer.release()
        doc = {
            "format": VIDEO_POSES_FORMAT,
            "version": 1,
            "video": out.name,
            "scene": world.scene.name,
            "fps": fps,
            "intrinsics": {
                "width": intr.width,
                "height": intr.height,
                "fx": intr.fx,
                "fy": intr.fy,
                "cx": intr.cx,
                "cy": intr.cy,
            },
            "camera_frame": "opencv (x right, y down, z forward); world z up, meters",
            "frames": [
                {"t_s": p.t_s, "T_world_cam": p.T_world_cam().ravel().round(6).tolist()}
                for p in poses
            ],
        }
        json_path = out.with_suffix(".poses.json")
        tmp_json.write_text(json.dumps(doc))
        os.replace(tmp, out)
        os.replace(tmp_json, json_path)
        return json_path
    finally:
        writer.release()
        Path(tmp).unlink(missing_ok=True)
        tmp_json.unlink(missing_ok=True)


def load_tour_poses(path: Path | str) -> tuple[str, list[np.ndarray]]:
    """The scene name and per-frame T_world_cam of a tour's ``.poses.json``."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
        if doc.get("format") != VIDEO_POSES_FORMAT:
            raise ValueError(f"not a {VIDEO_POSES_FORMAT} file")
        poses = [
            np.asarray(f["T_world_cam"], dtype=np.float64).reshape(4, 4) for f in doc["frames"]
        ]
        return str(doc["scene"]), poses
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise ValueError(f"{p}: cannot read tour poses: {err}") from None


def poses_path(video: Path | str) -> Path:
    """Where write_tour_video puts a video's poses: ``<name>.poses.json`` beside it."""
    return Path(video).with_suffix(".poses.json")


class TourPlayback:
    """A tour video's ground truth, frame by frame, for the simulator's stand-ins: the
    semantic sensor (SimView) and, for the privileged baseline, depth and pose
    (DepthPoseSource). Iterate follow(frames) to keep it on the frame being processed.
    PRIVILEGED: evaluation and the simulator's perception only; the RGB-only geometry
    never reads it."""

    def __init__(self, world: SimWorld, poses: list[np.ndarray], label_stride: int = 1) -> None:
        self._world = world
        self._poses = poses
        self._stride = label_stride
        self._index = -1
        self._cache: tuple[int, LabelOutput] | None = None

    @classmethod
    def for_video(cls, world: SimWorld, video: Path | str, label_stride: int = 1) -> TourPlayback:
        """The playback of a video that ranger sim video wrote (its poses file beside it).
        label_stride: see Renderer.render_labels (2: a quarter of the rays, for the semantic
        sensor alone; the privileged geometry's depth wants every pixel)."""
        scene, poses = load_tour_poses(poses_path(video))
        if scene != world.scene.name:
            raise ValueError(f"{video}: a tour of scene {scene!r}, not of {world.scene.name!r}")
        return cls(world, poses, label_stride)

    @property
    def world(self) -> SimWorld:
        return self._world

    @property
    def frame_index(self) -> int:
        return self._index

    def follow(self, frames: Iterable[Frame]) -> Iterator[Frame]:
        for f in frames:
            if not 0 <= f.index < len(self._poses):
                raise ValueError(
                    f"video frame {f.index} has no pose (the tour has {len(self._poses)})"
                )
            self._index = f.index
            yield f

    def render(self) -> LabelOutput:
        """The current frame's ground truth (its RGB is the video's own)."""
        if self._cache is None or self._cache[0] != self._index:
            self._cache = (
                self._index,
                self._world.renderer.render_labels(self._poses[self._index], self._stride),
            )
        return self._cache[1]

    def depth_and_pose(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        if frame.index != self._index:
            raise ValueError(f"asked about frame {frame.index}, the playback is at {self._index}")
        return self.render().depth_m, self._poses[self._index]
