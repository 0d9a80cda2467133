"""Rerun recordings of what the navigator thinks, fed by its event stream.

`RerunLogger.attach(navigator)` subscribes to the navigator's `StepEvent`s; the navigator
knows nothing about rerun. Entity layout (all in the map frame, meters, z up):

- ``world/robot/camera``: pinhole + `T_world_cam` + the camera image (every step)
- ``world/trajectory``: the path so far; ``world/goal``: the current target point
- ``world/keyframes/<i>``: each keyframe's camera frustum and its confident points
- ``world/objects``: fused objects as labelled boxes
- ``maps/nav``: obstacle / explored / frontier map; ``maps/value``: the current goal's value map
- ``status``: one text line per step (mode, action, target)
- ``ground_truth/...``: true trajectory and target objects, only logged by evaluation

Timeline ``step`` counts actions since the navigator's reset.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path

import cv2
import numpy as np
import rerun as rr
import rerun.blueprint as rrb

from ranger.envs.base import Action
from ranger.mapping.object_map import MappedObject
from ranger.navigator import Navigator, StepEvent
from ranger.viz.maps import encode_jpeg, fit_within, render_nav_map, render_value_map


class RerunMode(StrEnum):
    OFF = "off"
    SAVE = "save"
    SPAWN = "spawn"
    CONNECT = "connect"


@dataclass(frozen=True)
class RerunTarget:
    """Where a recording goes: ``off``, ``save:PATH.rrd``, ``spawn`` (a local viewer) or
    ``connect:ADDR`` (a running viewer, e.g. ``rerun+http://127.0.0.1:9876/proxy``)."""

    mode: RerunMode = RerunMode.OFF
    where: str = ""

    @classmethod
    def parse(cls, spec: str) -> RerunTarget:
        kind, _, rest = spec.strip().partition(":")
        try:
            mode = RerunMode(kind)
        except ValueError:
            raise ValueError(
                f"--rerun {spec!r}: expected off, save:PATH.rrd, spawn or connect:ADDR"
            ) from None
        if mode == RerunMode.SAVE and not rest:
            raise ValueError(f"--rerun {spec!r}: save needs a path, e.g. save:out/run.rrd")
        if mode in (RerunMode.OFF, RerunMode.SPAWN) and rest:
            raise ValueError(f"--rerun {spec!r}: {mode.value} takes no argument")
        return cls(mode, rest)

    @property
    def enabled(self) -> bool:
        return self.mode != RerunMode.OFF

    def for_episode(self, name: str) -> RerunTarget:
        """One recording per episode: save:DIR (or save:DIR/x.rrd) -> save:DIR/<name>.rrd."""
        if self.mode != RerunMode.SAVE:
            return self
        p = Path(self.where)
        folder = p.parent if p.suffix == ".rrd" else p
        return RerunTarget(RerunMode.SAVE, str(folder / f"{name}.rrd"))


@dataclass(frozen=True)
class RerunConfig:
    """image_max_px: camera images are downscaled to this longest side (JPEG); map_every /
    objects_every: log the 2D maps and the object boxes every this many steps (and at the
    end); points_per_keyframe: points logged per keyframe."""

    image_max_px: int = 320
    map_every: int = 10
    objects_every: int = 5
    points_per_keyframe: int = 2000


def blueprint() -> rrb.Blueprint:
    """The default layout: 3D map on the left; camera, maps and status on the right."""
    return rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(
                name="map (3D)",
                origin="/",
                contents=["+ /world/**", "+ /ground_truth/**"],
            ),
            rrb.Vertical(
                rrb.Spatial2DView(name="camera", origin="/world/robot/camera"),
                rrb.Horizontal(
                    rrb.Spatial2DView(name="obstacle / explored / frontier", origin="/maps/nav"),
                    rrb.Spatial2DView(name="value map", origin="/maps/value"),
                ),
                rrb.TextLogView(name="status", origin="/status"),
                row_shares=[3, 3, 1],
            ),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )


class RerunLogger:
    """Logs one navigator's steps to one rerun recording."""

    def __init__(
        self,
        target: RerunTarget,
        recording_name: str = "ranger",
        config: RerunConfig | None = None,
    ) -> None:
        if not target.enabled:
            raise ValueError("RerunLogger needs a target other than off")
        self.config = config or RerunConfig()
        self.target = target
        self.rec = rr.RecordingStream("ranger", recording_id=recording_name)
        bp = blueprint()
        if target.mode == RerunMode.SAVE:
            path = Path(target.where)
            path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(path, default_blueprint=bp)
        elif target.mode == RerunMode.SPAWN:
            self.rec.spawn(default_blueprint=bp)
        else:
            self.rec.connect_grpc(target.where or None, default_blueprint=bp)
        self.rec.send_recording_name(recording_name)
        self.rec.log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        self._nav: Navigator | None = None
        self._keyframes_logged: set[int] = set()
        self._objects_at = -1
        #: milliseconds spent logging each step (the loop's overhead)
        self.step_ms: list[float] = []

    def attach(self, navigator: Navigator) -> RerunLogger:
        """Subscribe to the navigator's event stream and log its camera model."""
        self._nav = navigator
        intr = navigator.intrinsics
        w, h, scale = fit_within(intr.width, intr.height, self.config.image_max_px)
        self._K = np.array(
            [
                [intr.fx * scale, 0.0, intr.cx * scale],
                [0.0, intr.fy * scale, intr.cy * scale],
                [0.0, 0.0, 1.0],
            ]
        )
        self._res = (w, h)  # the size of the JPEGs logged into this pinhole
        navigator.subscribe(self.on_step)
        return self

    # -- per step ------------------------------------------------------------------------
    def on_step(self, ev: StepEvent) -> None:
        if self._nav is None:
            return
        t0 = time.perf_counter()
        self._log_step(self._nav, ev)
        self.step_ms.append((time.perf_counter() - t0) * 1e3)

    def _log_step(self, nav: Navigator, ev: StepEvent) -> None:
        rec = self.rec
        rec.set_time("step", sequence=ev.step)
        with nav.lock:
            frame = nav.last_frame
            T = nav.last_T_world_cam
            traj = [(p.x_m, p.y_m) for p in nav.trajectory]
            new_kfs = [kf for kf in nav.memory if kf.index not in self._keyframes_logged]
            objects = list(nav.objects)
            grids = nav.grids
            maps_due = ev.step % self.config.map_every == 0 or ev.action is Action.STOP
            nav_img = value_img = None
            if grids is not None and maps_due:
                nav_img = render_nav_map(grids, nav.trajectory, objects, ev.target_xy)
                values = nav.goal_values()
                if values is not None:
                    value_img = render_value_map(grids, values, nav.trajectory, objects)
        if T is not None:
            self._log_camera("world/robot/camera", T)
        if frame is not None:
            rec.log(
                "world/robot/camera",
                rr.EncodedImage(
                    contents=encode_jpeg(frame.rgb, self.config.image_max_px),
                    media_type="image/jpeg",
                ),
            )
        floor_z = 0.0 if T is None else float(T[2, 3]) - nav.env.camera_height_m
        if len(traj) > 1:
            pts = np.column_stack([np.asarray(traj), np.full(len(traj), floor_z + 0.02)])
            rec.log("world/trajectory", rr.LineStrips3D([pts], colors=[(30, 90, 220)]))
        if ev.target_xy is not None:
            rec.log(
                "world/goal",
                rr.Points3D(
                    [(*ev.target_xy, floor_z + 0.05)],
                    radii=0.08,
                    colors=[(220, 30, 30)],
                    labels=[ev.target or "goal"],
                ),
            )
        else:
            rec.log("world/goal", rr.Clear(recursive=False))
        for kf in new_kfs:
            self._log_keyframe(kf.index, kf.T_world_cam, kf.points_world)
            self._keyframes_logged.add(kf.index)
        if objects and (
            ev.step - self._objects_at >= self.config.objects_every or ev.action is Action.STOP
        ):
            self._objects_at = ev.step
            self._log_objects(objects)
        if nav_img is not None:
            rec.log("maps/nav", rr.Image(nav_img))
        if value_img is not None:
            rec.log("maps/value", rr.Image(value_img))
        rec.log(
            "status",
            rr.TextLog(
                f"step {ev.step}: {ev.mode} {ev.action.value}"
                + (f" -> {ev.target}" if ev.target else "")
                + f" | {ev.objects} objects, {ev.keyframes} keyframes"
            ),
        )

    def _log_camera(self, path: str, T_world_cam: np.ndarray, frustum_only: bool = False) -> None:
        self.rec.log(
            path,
            rr.Transform3D(translation=T_world_cam[:3, 3], mat3x3=T_world_cam[:3, :3]),
            rr.Pinhole(
                image_from_camera=self._K,
                resolution=self._res,
                camera_xyz=rr.ViewCoordinates.RDF,
                image_plane_distance=0.3 if frustum_only else 0.6,
            ),
        )

    def _log_keyframe(self, index: int, T_world_cam: np.ndarray, points: np.ndarray) -> None:
        path = f"world/keyframes/{index}"
        self._log_camera(path, T_world_cam, frustum_only=True)
        n = self.config.points_per_keyframe
        pts = points[:: max(1, len(points) // n)]
        z = pts[:, 2]
        # colour by height so walls, furniture and floor read apart
        t = np.clip((z - z.min()) / max(float(np.ptp(z)), 1e-6) * 255, 0, 255).astype(np.uint8)
        colors = cv2.applyColorMap(t[:, None], cv2.COLORMAP_VIRIDIS)[:, 0, ::-1]
        self.rec.log(f"world/keyframe_points/{index}", rr.Points3D(pts, colors=colors, radii=0.01))

    def _log_objects(self, objects: Sequence[MappedObject]) -> None:
        mins, sizes, labels = [], [], []
        for o in objects:
            lo, hi = o.bbox
            mins.append(lo)
            sizes.append(np.maximum(hi - lo, 0.02))
            labels.append(f"{o.label} #{o.id} ({o.confidence:.2f})")
        self.rec.log(
            "world/objects",
            rr.Boxes3D(mins=mins, sizes=sizes, labels=labels, colors=[(200, 40, 160)]),
        )

    # -- evaluation only ---------------------------------------------------------------------
    def log_ground_truth(
        self,
        trajectory_xy: Sequence[tuple[float, float]],
        target_boxes: Sequence[tuple[np.ndarray, np.ndarray]],
        label: str,
    ) -> None:
        """The simulator's truth, kept apart under ground_truth/ (static: it is the answer)."""
        if len(trajectory_xy) > 1:
            pts = np.column_stack([np.asarray(trajectory_xy), np.full(len(trajectory_xy), 0.03)])
            self.rec.log(
                "ground_truth/trajectory",
                rr.LineStrips3D([pts], colors=[(40, 200, 40)]),
                static=True,
            )
        if target_boxes:
            self.rec.log(
                "ground_truth/targets",
                rr.Boxes3D(
                    mins=[lo for lo, _ in target_boxes],
                    sizes=[hi - lo for lo, hi in target_boxes],
                    labels=[label] * len(target_boxes),
                    colors=[(40, 200, 40)],
                ),
                static=True,
            )

    def close(self) -> None:
        """Flush and finish the recording."""
        self.rec.flush()
        self.rec.disconnect()
