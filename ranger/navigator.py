"""The perception-planning-action loop: find(query), go_to(target), with an event stream."""

from __future__ import annotations

import copy
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from enum import StrEnum

import cv2
import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.context.attach import AttachConfig, AttachReport, PriorAttacher
from ranger.context.place import PlaceIndex, PlaceIndexConfig
from ranger.context.prior import PriorMap, absorb_grids, absorb_index, absorb_keyframes
from ranger.envs.base import Action, Environment, Frame
from ranger.geometry.base import (
    GeometryBackend,
    GeometryEstimate,
    PointMap,
)
from ranger.mapping.floor_scan import FloorScanConfig, floor_scan
from ranger.mapping.grids import GridConfig, OccupancyGrids
from ranger.mapping.ground_contact import (
    GroundContactConfig,
    SeenFoot,
)
from ranger.mapping.object_map import (
    MappedObject,
    ObjectMap,
    ObjectMapConfig,
    objects_in_view,
    objects_under_boxes,
)
from ranger.mapping.observations import DetectionLifter
from ranger.mapping.value_map import ValueMap
from ranger.memory.keyframes import Keyframe, KeyframeMemory, MemoryConfig, point_strips
from ranger.perception.base import (
    BatchDetector,
    Detector,
    Embedder,
    FloorSegmenter,
    Perception,
    Segmenter,
)
from ranger.planning.arrival import Arrival
from ranger.planning.fmm import LEVEL_PITCH_RAD, FMMPlanner, LocalPlannerConfig, Pose2D
from ranger.planning.high_level import (
    BanReason,
    GoalDistance,
    HierarchicalPlanner,
    Mode,
    PlanContext,
    PlannerConfig,
    Target,
    TargetKey,
    TargetKind,
    disk_mask,
)


class StopReason(StrEnum):
    REACHED = "reached"  # stopped at the target
    NOT_FOUND = "not_found"  # nothing reachable left to explore
    STEP_LIMIT = "step_limit"
    UNREACHABLE = "unreachable"
    CANCELLED = "cancelled"


@dataclass(frozen=True)
class NavigatorSettings:
    """Loop settings: perception on every frame or on keyframes only, the vocabulary the
    detector is prompted with besides the goal, and a random-walk policy for the floor
    baseline (stop_probability per step); initial_scan_turns: turns in place at the start of
    a fresh map (a look around costs steps but no path length) unless a goal shows up;
    initial_floor_scan_turns: after that, the same look around with the camera tilted down
    (one look down, these many turns; then the pitch of explore_pitch_rad): a level camera
    sees no floor within about 1.4 m, so without it the floor scan leaves a ring of unknown
    round the start, whose frontiers hold the robot there, and the walls of a small room
    out of the map until it bumps into them;
    explore_pitch_rad: the camera pitch to explore at (radians, up positive; a whole number
    of the robot's look steps, 30 degrees in the simulator): the navigator looks down or up
    to it before it moves toward a frontier, and levels again for anything else (an object
    to reach or verify). Looking down 30 degrees the picture still reaches the horizon and
    meets the floor 0.47 m out instead of 1.43 m, so the floor scan maps the walls and feet
    the robot drives toward; level, it bumped into what it had not seen from afar;
    parallax_moves: forward steps taken while almost nothing is mapped (less than
    parallax_area_m2) and there is nothing to head for: monocular depth needs a baseline,
    and turning in place gives none; mask_depth_band: keep only a detection's points within
    this fraction (at least 0.25 m) of its median depth (None keeps all: exact depth);
    max_mark_clears: times per call that a robot boxed in by its own collision marks clears
    them and tries again (move_base's "clear costmap" recovery); stuck_min_hits: when a
    find() has nothing reachable left, it plans for the rest of the call on a map in which
    depth obstacles take the first of these many points (OccupancyGrids.with_min_hits),
    then the next when that is exhausted too, before it gives up (empty: it gives up);
    monocular depth noise, inflated by the body radius, closes doorways, while a real
    obstacle it then drives at is hit often or bumped into;
    blocked_arc_deg: a forward move that did not happen, the second or later in a row,
    marks the front of the body over this arc as obstacle (a first one, or any with 0, the
    cell straight ahead). A wall that a pose error moved off the map is met at an angle,
    and one cell ahead let the planner steer a few degrees aside and bump again, for a
    hundred steps; the whole arc on the first bump sent the robot round a corner it had
    only clipped;
    verify_looks: turns an arrival may spend looking for an object it has to verify; one
    that is not confirmed or rejected by then is given up (an object the map puts beside
    the robot, but behind a wall, is never in view, and the looks went on until the
    target's step budget ran out); retrace_max_bumps: once nothing else is reachable, a
    find() retraces the path walked, collision marks or not (a tight doorway the robot came
    through took bumps, and their marks closed it behind it), until it has bumped this many
    times more, or three times in a row (0: it never retraces). Seed-103-0-004, `rgb`:
    the way back along the path walked ran between a kitchen counter and a table, 0.5 m
    apart, and the robot spent all twelve bumps on the counter without moving."""

    perceive_every_frame: bool = True
    vocabulary: tuple[str, ...] = ()
    random_policy: bool = False
    random_stop_probability: float = 0.01
    initial_scan_turns: int = 11
    initial_floor_scan_turns: int = 0
    parallax_moves: int = 12
    parallax_area_m2: float = 1.5
    mask_depth_band: float | None = None
    max_mark_clears: int = 3
    stuck_min_hits: tuple[int, ...] = ()
    blocked_arc_deg: float = 0.0
    verify_looks: int = 16
    retrace_max_bumps: int = 12
    explore_pitch_rad: float = 0.0
    seed: int = 0


@dataclass(frozen=True)
class StepEvent:
    """Emitted after every action: what the navigator did and why. step counts every
    action since reset(); step_in_call those of the running find / go_to; pose: after the
    action (map frame, meters and radians); target_xy: the target's point (meters);
    step_ms: the agent-side time of the step."""

    step: int
    step_in_call: int
    mode: str
    action: Action
    pose: Pose2D
    target: str
    target_xy: tuple[float, float] | None
    objects: int
    keyframes: int
    step_ms: float


@dataclass(frozen=True)
class ObjectSummary:
    """A mapped object as reported to callers (positions in meters, map frame);
    contact_range_m: set when its position is a ground-contact stand-in seen from that range
    (no depth yet; about 10% of the range is its error)."""

    id: int
    label: str
    confidence: float
    position: tuple[float, float, float]
    size: tuple[float, float, float]
    observations: int
    contact_range_m: float | None = None

    @classmethod
    def of(cls, o: MappedObject) -> ObjectSummary:
        lo, hi = o.bbox
        c = o.center
        return cls(
            o.id,
            o.label,
            float(o.confidence),
            (float(c[0]), float(c[1]), float(c[2])),
            (float(hi[0] - lo[0]), float(hi[1] - lo[1]), float(hi[2] - lo[2])),
            o.n_detections,
            o.contact_range_m,
        )


@dataclass(frozen=True)
class NavResult:
    """Outcome of find / go_to."""

    found: bool
    reason: StopReason
    steps: int
    path_length_m: float
    object: ObjectSummary | None
    distance_m: float | None
    agent_step_ms: tuple[float, ...] = field(default=(), repr=False)


@dataclass(frozen=True)
class PlanPreview:
    """A dry run: the mode and target the planner would pick now, its position (world x, y
    in meters; None, with mode "none", when there is nothing to head for) and the travel
    distance on the current map (meters; None when unreachable)."""

    mode: str
    target: str
    target_xy: tuple[float, float] | None
    distance_m: float | None
    reachable: bool


#: turns of the look round (30 degrees each) before a search with nothing to go to gives up
_LOOK_ROUND_TURNS = 12

#: longest free-text query accepted (characters)
MAX_QUERY_CHARS = 500


def _check_query(query: str) -> str:
    q = query.strip()
    if not q:
        raise ValueError("query must not be empty")
    if len(q) > MAX_QUERY_CHARS:
        raise ValueError(f"query is {len(q)} characters; at most {MAX_QUERY_CHARS} are accepted")
    return q


def _check_steps(max_steps: int) -> None:
    if max_steps < 1:
        raise ValueError(f"max_steps must be >= 1, got {max_steps}")


def resize_to_width(rgb: np.ndarray, width_px: int) -> np.ndarray:
    """The image scaled to width_px (never enlarged), aspect kept."""
    h, w = rgb.shape[:2]
    if w <= width_px:
        return rgb.copy()
    return cv2.resize(rgb, (width_px, round(h * width_px / w)), interpolation=cv2.INTER_AREA)


@dataclass(frozen=True)
class NavigatorConfig:
    """Everything the loop needs except the swappable parts."""

    grid: GridConfig = field(default_factory=GridConfig)
    objects: ObjectMapConfig = field(default_factory=ObjectMapConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    local: LocalPlannerConfig = field(default_factory=LocalPlannerConfig)
    memory: MemoryConfig = field(default_factory=MemoryConfig)
    settings: NavigatorSettings = field(default_factory=NavigatorSettings)
    place: PlaceIndexConfig = field(default_factory=PlaceIndexConfig)
    attach: AttachConfig = field(default_factory=AttachConfig)
    contact: GroundContactConfig = field(default_factory=GroundContactConfig)
    floor_scan: FloorScanConfig = field(default_factory=FloorScanConfig)


class Navigator:
    """RANGER's loop over an Environment with swappable geometry and perception.

    Maps persist across calls until reset(); each find / go_to runs until success, give-up,
    the step limit or cancel(). goal_distance: ground truth for the oracle-frontier bound
    (required by planner.frontier_choice ORACLE only). It is the truth of one goal, that of
    an evaluation episode: find() with another query would be guided to the wrong place.
    """

    def __init__(
        self,
        env: Environment,
        geometry: GeometryBackend,
        detector: Detector,
        segmenter: Segmenter,
        embedder: Embedder,
        config: NavigatorConfig | None = None,
        intrinsics: CameraIntrinsics | None = None,
        floor: FloorSegmenter | None = None,
        goal_distance: GoalDistance | None = None,
    ) -> None:
        self.env = env
        self.geometry = geometry
        self.detector = detector
        self.segmenter = segmenter
        self.embedder = embedder
        self.floor = floor
        self._config = config or NavigatorConfig()
        if self.config.floor_scan.enabled and floor is None:
            raise ValueError(
                "the configuration enables the floor scan but no floor segmenter was given "
                "(pass floor=..., or set floor_scan.enabled=False)"
            )
        intr = intrinsics or env.intrinsics
        if intr is None:
            raise ValueError(
                "camera intrinsics are unknown: pass intrinsics (e.g. CameraIntrinsics.from_hfov)"
            )
        self.intrinsics = intr
        self._lifter = DetectionLifter(
            segmenter,
            embedder,
            intr,
            self.config.contact,
            self.config.settings.mask_depth_band,
        )
        self.local = FMMPlanner(self.config.local)
        self.planner = HierarchicalPlanner(self.config.planner, goal_distance)
        self._listeners: list[Callable[[StepEvent], None]] = []
        self._cancel = threading.Event()
        #: held while a step changes the maps; readers on other threads take it too
        self.lock = threading.RLock()
        self._rng = np.random.default_rng(self.config.settings.seed)
        self._vocab_emb = (
            embedder.embed_texts([v.replace("_", " ") for v in self.config.settings.vocabulary])
            if self.config.settings.vocabulary
            else np.zeros((0, embedder.dim))
        )
        self.reset()

    @property
    def config(self) -> NavigatorConfig:
        """The configuration the navigator was built with (fixed: the stages took their
        parts of it at construction)."""
        return self._config

    @classmethod
    def with_perception(
        cls,
        env: Environment,
        geometry: GeometryBackend,
        perception: Perception,
        config: NavigatorConfig | None = None,
        intrinsics: CameraIntrinsics | None = None,
        goal_distance: GoalDistance | None = None,
    ) -> Navigator:
        """A navigator whose detector, segmenter, embedder and floor segmenter are
        perception's (goal_distance: see Navigator)."""
        return cls(
            env,
            geometry,
            perception.detector,
            perception.segmenter,
            perception.embedder,
            config,
            intrinsics,
            floor=perception.floor,
            goal_distance=goal_distance,
        )

    # -- state ---------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget maps, objects and keyframes (a new place or episode)."""
        self.geometry.reset()
        self.grids: OccupancyGrids | None = None
        self.objects = ObjectMap(self.config.objects)
        self.memory = KeyframeMemory(self.config.memory)
        self.planner.reset()
        self.trajectory: list[Pose2D] = []
        self.last_frame: Frame | None = None
        self.last_estimate: GeometryEstimate | None = None
        #: keyframes of the live map, for attaching videos added later
        self.place_index = PlaceIndex(self.intrinsics, self.config.place)
        self._attacher = PriorAttacher(self.config.attach)
        self.steps = 0
        self._call_start = 0
        self._last_action: Action | None = None
        self._goal_text: str | None = None
        self._value: ValueMap | None = None
        self._blocked_in_row = 0
        self._last_blocked = False  # the latest action was a forward move that did not happen
        #: floor contacts seen in the last few steps (the arrival check goes by them)
        self._feet: list[SeenFoot] = []
        #: what the robot does at a target, from the config (rebuilt by reset(); tests may
        #: swap its contact settings between calls, as they do the planner's config)
        self.arrival = Arrival(
            self.config.contact,
            self.config.settings.verify_looks,
            self.config.planner.tau_obs,
            self.config.local.radius_m,
        )
        self._scan_turns = 0
        self._parallax_moves = 0
        self._parallax_turns = 0
        self._forgiven = False
        self._stuck = 0
        self._retrace = False
        self._retrace_bumps = 0
        self._mark_clears = 0
        self._env_ms = 0.0

    def subscribe(self, listener: Callable[[StepEvent], None]) -> None:
        """Call listener(event) after every step."""
        self._listeners.append(listener)

    def cancel(self) -> None:
        """Ask the running call to stop after the current step (thread-safe)."""
        self._cancel.set()

    @property
    def goal_text(self) -> str | None:
        """The free-text goal of the last find(), if any."""
        return self._goal_text

    @property
    def last_T_world_cam(self) -> np.ndarray | None:
        """The camera pose of the last frame (map frame), if any."""
        return None if self.last_estimate is None else self.last_estimate.T_world_cam

    @property
    def pose(self) -> Pose2D | None:
        return self.trajectory[-1] if self.trajectory else None

    # -- perception + mapping --------------------------------------------------------------
    def _observe(self) -> None:
        t0 = time.perf_counter()
        frame = self.env.observe()
        self._env_ms = (time.perf_counter() - t0) * 1e3
        with self.lock:
            self._integrate(frame)

    def ingest(self, frame: Frame) -> GeometryEstimate:
        """Map a frame that no action of this navigator produced (a video's): the geometry
        gets no command. Returns the geometry's estimate."""
        with self.lock:
            self._last_action = None
            self._integrate(frame, video=True)
            assert self.last_estimate is not None
            return self.last_estimate

    def _integrate(self, frame: Frame, video: bool = False) -> None:
        self.last_frame = frame
        geo = self.geometry.track(frame, self._last_action)
        self.last_estimate = geo
        if self.grids is None:
            self.grids = OccupancyGrids(
                self.config.grid, (float(geo.T_world_cam[0, 3]), float(geo.T_world_cam[1, 3]))
            )
        pose = Pose2D.from_T_world_cam(geo.T_world_cam)
        self.grids.integrate(geo)
        floor_px = None
        if self.floor is not None and self.config.floor_scan.enabled and geo.tracking_ok:
            # a lost frame's pose is only a prediction: its scan would draw walls askew
            floor_px = self.floor.segment_floor(frame)
            scan = floor_scan(
                floor_px,
                self.intrinsics,
                geo.T_world_cam,
                geo.floor_z_m,
                self.config.floor_scan,
            )
            self.grids.integrate_floor_scan(scan)
        self.grids.mark_footprint(pose.x_m, pose.y_m, self.config.local.radius_m)
        self._last_blocked = self._last_action == Action.MOVE_FORWARD and not geo.moved
        if self._last_blocked:
            # a first bump may be a clipped edge (one cell, as it was); a second in a row is
            # something across the way
            arc = self.config.settings.blocked_arc_deg if self._blocked_in_row else 0.0
            self.grids.mark_blocked_ahead(
                pose.x_m, pose.y_m, pose.yaw_rad, self.config.local.radius_m, math.radians(arc)
            )
            self._blocked_in_row += 1
            if self._retrace:
                self._retrace_bumps += 1
                if self._blocked_in_row >= 3:
                    # three in a row where it stands: the path walked is shut here, not
                    # clipped, and the bumps left would all be spent on this one spot
                    self._retrace_bumps = self.config.settings.retrace_max_bumps
        elif self._last_action == Action.MOVE_FORWARD:
            self._blocked_in_row = 0
        if self._attacher.pending and geo.tracking_ok:
            for prior, T in self._attacher.offer_frame(
                frame.rgb, geo.T_world_cam, self.env.camera_height_m, pose.pitch_rad, self.steps
            ):
                self._merge(prior, T)
        if geo.is_keyframe or self.config.settings.perceive_every_frame:
            self._perceive(frame, geo, floor_px)
        pc = self.config.place
        if (
            video
            and not geo.is_keyframe
            and geo.tracking_ok
            and geo.point_map is not None
            and not self.place_index.covers(
                geo.T_world_cam, pc.video_spacing_m, pc.video_spacing_rad
            )
        ):
            self._index_place(frame, geo.T_world_cam, geo.point_map)
        self.trajectory.append(pose)

    def look(self) -> None:
        """Observe once if nothing has been seen yet (looking does not move the robot)."""
        if self.grids is None:
            self._observe()

    # -- contextual video --------------------------------------------------------------------
    def add_prior(self, prior: PriorMap) -> AttachReport:
        """Add a video's prior map. It is merged at once when its keyframes are recognised in
        the live map, else it stays pending and every tracked frame tries to attach it (see
        ranger.context.attach); until then the robot explores as without it. The prior is
        not changed, so one preview can serve several episodes."""
        with self.lock:
            self._attacher.add(prior)
            if self.grids is not None:
                self._attach_by_index()
            return self._attacher.report(prior)

    @property
    def attachments(self) -> tuple[AttachReport, ...]:
        """One report per prior added since reset(), in order."""
        return self._attacher.reports()

    def _attach_by_index(self) -> None:
        for prior, T in self._attacher.offer_index(self.place_index, self.steps):
            self._merge(prior, T)

    def _merge(self, prior: PriorMap, T_live_prior: np.ndarray) -> None:
        assert self.grids is not None
        absorb_grids(self.grids, prior.grids, T_live_prior)
        self.objects.absorb(prior.objects, T_live_prior, self.steps)
        kfs = absorb_keyframes(self.memory, prior.keyframes, T_live_prior)
        if self._value is not None:
            self._value.add_keyframes(kfs)
        absorb_index(self.place_index, prior.index, T_live_prior)
        if self._attacher.pending:
            # the others may match what this one brought
            self._attach_by_index()

    def _prompt(self) -> list[str]:
        goal = self._goal_text
        vocab = [v.replace("_", " ") for v in self.config.settings.vocabulary]
        return ([goal] if goal else []) + [v for v in vocab if v != goal]

    def _perceive(
        self, frame: Frame, geo: GeometryEstimate, floor_px: np.ndarray | None = None
    ) -> None:
        prompt = self._prompt()
        dets = self.detector.detect(frame, prompt)
        obs = self._lifter.lift(
            frame, dets, geo.point_map, geo.T_world_cam, geo.floor_z_m, floor_px
        )
        ids = self.objects.update(obs, self.steps)
        if self.grids is not None:
            cam_xy = (float(geo.T_world_cam[0, 3]), float(geo.T_world_cam[1, 3]))
            for o in obs:
                if o.contact_range_m is None:  # depth's points, not a stand-in's
                    self.grids.add_detected(o.points_world, cam_xy, geo.floor_z_m)
        keep = self.steps - self.config.contact.foot_memory_steps
        self._feet = [f for f in self._feet if f.step > keep] + [
            SeenFoot(i, o.label, o.foot_xy_m, self.steps)
            for i, o in zip(ids, obs, strict=True)
            if i >= 0 and o.foot_xy_m is not None
        ]
        in_view = self._objects_in_view(geo)
        h, w = frame.rgb.shape[:2]
        vouched = objects_under_boxes(
            self.objects, in_view, dets, geo.T_world_cam, self.intrinsics, (w, h)
        )
        self.objects.note_visibility(in_view, {i for i in ids if i >= 0}, vouched)
        pm = geo.point_map
        if geo.is_keyframe and pm is not None:
            mc = self.config.memory
            pts = pm.confident_world_points(geo.T_world_cam)
            pts = pts[:: max(1, len(pts) // mc.points_per_keyframe)].astype(np.float32)
            kept = resize_to_width(frame.rgb, mc.image_width_px) if mc.keep_images else None
            strips = strip_of = None
            if mc.value_strips > 1:
                strips = self.embedder.embed_strips(frame, mc.value_strips)
                strip_of = point_strips(pts, geo.T_world_cam, self.intrinsics, mc.value_strips)
            kf = Keyframe(
                self.memory.next_index(),
                frame.index,
                cv2.resize(frame.rgb, mc.thumbnail_px, interpolation=cv2.INTER_AREA),
                geo.T_world_cam,
                pts,
                self.embedder.embed_frame(frame),
                tuple(dets),
                frozenset(prompt),
                kept,
                pm if mc.keep_images else None,
                strips,
                strip_of,
            )
            self.memory.add(kf)
            if self._value is not None:
                self._value.add_keyframes([kf])
            self._index_place(frame, geo.T_world_cam, pm)

    def _index_place(self, frame: Frame, T_world_cam: np.ndarray, point_map: PointMap) -> None:
        self.place_index.add(
            self.place_index.entry(frame.rgb, T_world_cam, point_map, self.env.camera_height_m)
        )

    def detect_in_memory(
        self, query: str, cancel: threading.Event | None = None, chunk: int = 8
    ) -> int:
        """Look for query in the kept keyframe images whose detector prompt lacked it, newest
        first, chunk keyframes per (batched) detector call; what is found joins the object
        map. Keyframes already prompted with it are not detected again, and a set cancel
        stops between chunks. The models run outside the navigator's lock, so read-only
        queries keep answering. Returns keyframes processed."""
        with self.lock:
            todo = [
                kf
                for kf in reversed(list(self.memory))
                if kf.image is not None and kf.point_map is not None and query not in kf.prompted
            ]
        done = 0
        for i in range(0, len(todo), max(1, chunk)):
            if cancel is not None and cancel.is_set():
                break
            part = todo[i : i + chunk]
            frames = [Frame(kf.image, 0.0, kf.frame_index) for kf in part if kf.image is not None]
            if isinstance(self.detector, BatchDetector):
                found = self.detector.detect_many(frames, [query])
            else:
                found = [self.detector.detect(f, [query]) for f in frames]
            lifted = [
                self._lifter.lift(f, dets, kf.point_map, kf.T_world_cam)
                for kf, f, dets in zip(part, frames, found, strict=True)
            ]
            with self.lock:
                for kf, f, dets, obs in zip(part, frames, found, lifted, strict=True):
                    self.objects.update(obs, self.steps)
                    # detections are kept in camera pixels, like those made live
                    sx, sy = self.intrinsics.width / f.width, self.intrinsics.height / f.height
                    scaled = tuple(
                        replace(
                            d,
                            box_xyxy=(
                                d.box_xyxy[0] * sx,
                                d.box_xyxy[1] * sy,
                                d.box_xyxy[2] * sx,
                                d.box_xyxy[3] * sy,
                            ),
                        )
                        for d in dets
                    )
                    self.memory.update(
                        replace(
                            kf, detections=kf.detections + scaled, prompted=kf.prompted | {query}
                        )
                    )
            done += len(part)
        return done

    def _objects_in_view(self, geo: GeometryEstimate) -> set[int]:
        if geo.point_map is None:
            return set()
        grids = self.grids
        hidden = None
        if grids is not None:
            ob = grids.obstacle
            cam_xy = geo.T_world_cam[:2, 3]

            def hidden(xy: np.ndarray) -> bool:
                return grids.sight_blocked(cam_xy, xy, ob)

        return objects_in_view(
            self.objects, geo.point_map, geo.T_world_cam, self.intrinsics, hidden_in_map=hidden
        )

    # -- planning ----------------------------------------------------------------------------
    def _context(
        self,
        pose: Pose2D,
        goal_emb: np.ndarray,
        reach: np.ndarray,
        value: ValueMap | None = None,
        grids: OccupancyGrids | None = None,
    ) -> PlanContext:
        value = value or self._value
        grids = grids if grids is not None else self.grids
        assert grids is not None and value is not None
        objs = list(self.objects)
        # the best the goal can match anything the detector is prompted with (1.0 for a vocabulary word)
        best = float((self._vocab_emb @ goal_emb).max()) if len(self._vocab_emb) else 1.0
        return PlanContext(grids, objs, goal_emb, best, value.values(objs), reach, self.steps)

    def _new_value_map(self, goal_embedding: np.ndarray) -> ValueMap:
        """A value map for a goal over every keyframe in memory."""
        assert self.grids is not None
        vm = ValueMap(self.grids, goal_embedding)
        vm.add_keyframes(self.memory)
        return vm

    def goal_values(self) -> np.ndarray | None:
        """(H, W) value map of the running (or last) find() goal; None when there is none."""
        with self.lock:
            if self._value is None:
                return None
            return self._value.values(list(self.objects))

    def value_map(self, query: str) -> np.ndarray | None:
        """(H, W) value map of a free-text goal over the current memory (NaN where unseen);
        None before the first frame. Read-only: the running goal's map is untouched."""
        with self.lock:
            if self.grids is None:
                return None
            return self._new_value_map(self.embedder.embed_texts([query])[0]).values(
                list(self.objects)
            )

    def preview(
        self, query: str | None = None, target: int | str | tuple[float, float] | None = None
    ) -> PlanPreview:
        """What find(query) or go_to(target) would head for now, without moving (a dry run).

        The planner's memory (current target, blacklist) is left as it was. Observes once
        if nothing has been seen yet (looking does not move the robot)."""
        if (query is None) == (target is None):
            raise ValueError("give exactly one of query or target")
        if self.grids is None:
            self._observe()
        with self.lock:
            assert self.grids is not None
            pose = self.trajectory[-1]
            if query is not None:
                emb = self.embedder.embed_texts([_check_query(query)])[0]
                vm = self._new_value_map(emb)
                reach = self.local.reach_field(self.grids, pose)
                planner = copy.deepcopy(self.planner)
                tgt = planner.select(self._context(pose, emb, reach, vm))
            else:
                assert target is not None
                tgt = self._fixed_target(self.resolve_target(target), pose)
                include = tgt.goal_mask if tgt is not None else None
                reach = self.local.reach_field(self.grids, pose, include=include)
            if tgt is None:
                return PlanPreview("none", "nothing to head for", None, None, tgt is not None)
            d = reach[tgt.goal_mask]
            dist = float(d.min()) if d.size and np.isfinite(d).any() else None
            return PlanPreview(tgt.mode.value, tgt.description, tgt.xy, dist, dist is not None)

    # -- the loop ----------------------------------------------------------------------------

    def find(
        self, query: str, max_steps: int = 500, cancel: threading.Event | None = None
    ) -> NavResult:
        """Explore and approach until an object matching the free-text query is reached.

        cancel: a per-call event (set it from any thread to stop after the current step; if
        it is already set, nothing moves); without one, cancel() stops the call."""
        query = _check_query(query)
        _check_steps(max_steps)
        self._goal_text = query
        goal_emb = self.embedder.embed_texts([query])[0]
        if cancel is None:
            self._cancel.clear()
        self.detect_in_memory(query, cancel or self._cancel)
        return self._run(goal_emb, None, max_steps, cancel)

    def go_to(
        self,
        target: int | str | tuple[float, float],
        max_steps: int = 500,
        cancel: threading.Event | None = None,
    ) -> NavResult:
        """Go to a mapped object id, the best mapped object with a label, or a map point (x, y) m."""
        _check_steps(max_steps)
        if self.grids is None:
            self._observe()
        with self.lock:
            fixed = self.resolve_target(target)
        return self._run(None, fixed, max_steps, cancel)

    def resolve_target(self, target: int | str | tuple[float, float]) -> int | tuple[float, float]:
        """An object id or a point from what go_to accepts; ValueError when nothing matches."""
        if isinstance(target, tuple):
            return target
        if isinstance(target, int):
            if self.objects.get(target) is None:
                raise ValueError(f"no mapped object with id {target}")
            return target
        emb = self.embedder.embed_texts([_check_query(target)])[0]
        objs = sorted(self.objects, key=lambda x: -float(x.feature @ emb))
        if not objs or float(objs[0].feature @ emb) < 0.5:
            raise ValueError(f"no mapped object matches {target!r}")
        return objs[0].id

    def _run(
        self,
        goal_emb: np.ndarray | None,
        fixed: int | tuple[float, float] | None,
        max_steps: int,
        cancel: threading.Event | None = None,
    ) -> NavResult:
        if cancel is None:
            self._cancel.clear()
            cancel = self._cancel
        self._forgiven = False
        self._stuck = 0
        self._retrace = False
        self._retrace_bumps = 0
        self._mark_clears = 0
        if self.grids is None:
            self._observe()
        assert self.grids is not None
        if goal_emb is not None:
            self._value = self._new_value_map(goal_emb)
        path = 0.0
        times: list[float] = []
        start = self._call_start = self.steps
        chosen: MappedObject | None = None
        reason = StopReason.STEP_LIMIT
        while self.steps - start < max_steps:
            if cancel.is_set():
                reason = StopReason.CANCELLED
                break
            t0 = time.perf_counter()
            pose = self.trajectory[-1]
            with self.lock:
                action, target, mode = self._decide(pose, goal_emb, fixed)
            if action is None:
                reason = StopReason.NOT_FOUND if goal_emb is not None else StopReason.UNREACHABLE
                break
            dt_decide = time.perf_counter() - t0
            self.env.act(action)
            self._last_action = action
            self.steps += 1
            if action == Action.STOP:
                times.append(dt_decide * 1e3)
                reason = StopReason.REACHED
                if target is not None and target.object_id is not None:
                    chosen = self.objects.get(target.object_id)
                self._emit(action, pose, target, mode, dt_decide * 1e3)
                break
            t1 = time.perf_counter()
            self._observe()
            # agent-side time: perception + mapping + planning, not the camera (rendering)
            dt = dt_decide + (time.perf_counter() - t1) - self._env_ms / 1e3
            times.append(dt * 1e3)
            new = self.trajectory[-1]
            path += math.hypot(new.x_m - pose.x_m, new.y_m - pose.y_m)
            self._emit(action, new, target, mode, dt * 1e3)
        found = reason == StopReason.REACHED and (goal_emb is None or chosen is not None)
        summary = ObjectSummary.of(chosen) if chosen is not None else None
        dist = None
        if chosen is not None and self.trajectory:
            p = self.trajectory[-1]
            dist = chosen.distance_xy_m(p.x_m, p.y_m)
        return NavResult(found, reason, self.steps - start, path, summary, dist, tuple(times))

    def _emit(
        self, action: Action, pose: Pose2D, target: Target | None, mode: str, ms: float
    ) -> None:
        ev = StepEvent(
            self.steps,
            self.steps - self._call_start,
            mode,
            action,
            pose,
            target.description if target else "",
            target.xy if target else None,
            len(self.objects),
            len(self.memory),
            ms,
        )
        for fn in self._listeners:
            fn(ev)

    def _decide(
        self, pose: Pose2D, goal_emb: np.ndarray | None, fixed: int | tuple[float, float] | None
    ) -> tuple[Action | None, Target | None, str]:
        s = self.config.settings
        assert self.grids is not None
        if s.random_policy:
            if self._rng.random() < s.random_stop_probability:
                return Action.STOP, None, "random"
            return (
                [Action.MOVE_FORWARD, Action.MOVE_FORWARD, Action.TURN_LEFT, Action.TURN_RIGHT][
                    int(self._rng.integers(4))
                ],
                None,
                "random",
            )
        fixed_target = self._fixed_target(fixed, pose) if goal_emb is None else None
        include = fixed_target.goal_mask if fixed_target is not None else None
        g = self._planning_grids()
        reach = self._reach(g, pose, include=include)
        relaxed = 0  # how many of local.relaxed_radii_m the reach field has tried
        levels = len(self.config.local.relaxed_radii_m)
        # each reset below (marks cleared, frontiers forgiven, the map loosened) may walk
        # the relaxations again
        for _ in range(4 + 4 * levels):
            if goal_emb is not None:
                target = self.planner.select(self._context(pose, goal_emb, reach, grids=g))
            else:
                target = fixed_target
            if target is None and relaxed < levels:
                # nothing reachable with this inflation: try squeezing through with less
                relaxed += 1
                reach = self._reach(g, pose, relaxed=relaxed)
                continue
            if target is None and self._clear_marks():
                relaxed = 0
                reach = self._reach(g, pose, include=include)
                continue
            if target is None:
                # nothing to go to: look around once before giving up
                if self._scan_turns < _LOOK_ROUND_TURNS:
                    self._scan_turns += 1
                    return Action.TURN_LEFT, None, "scan"
                if (
                    self._parallax_moves < s.parallax_moves
                    and self.grids.explored_area_m2() < s.parallax_area_m2
                ):
                    # still nothing mapped (an RGB-only start: turning in place gives no
                    # depth): step forward for a baseline; when blocked, turn 90 degrees
                    # away and try again (turning on and on gave no baseline either)
                    if self._blocked_in_row and self._parallax_turns < 3:
                        self._parallax_turns += 1
                        return Action.TURN_LEFT, None, "parallax"
                    self._parallax_turns = 0
                    self._parallax_moves += 1
                    return Action.MOVE_FORWARD, None, "parallax"
                # frontiers given up earlier (bumps, no progress) get one more chance
                if goal_emb is not None and not self._forgiven and self.planner.forgive_frontiers():
                    self._forgiven = True
                    self._scan_turns = 0
                    relaxed = 0
                    reach = self._reach(g, pose, include=include)
                    continue
                if goal_emb is not None and self._loosen_map():
                    g = self._planning_grids()
                    self._scan_turns = _LOOK_ROUND_TURNS  # looked round already
                    relaxed = 0
                    reach = self._reach(g, pose)
                    continue
                return None, None, "done"
            self._scan_turns = 0
            if target.mode == Mode.EXPLORE:
                look = self._initial_look(pose)
                if look is not None:
                    self.planner.not_pursued()
                    return look, target, "scan"
            plan = self.local.plan(g, target.goal_mask, pose, reach)
            if plan.reached:
                act = self.arrival.act(
                    pose,
                    target,
                    self.steps,
                    self.planner,
                    self.objects,
                    self.grids,
                    self._feet,
                    self._last_blocked,
                )
                if act is not None:
                    return act, target, target.mode.value
                if goal_emb is None:
                    # a fixed object to approach closer (approach_closer): its new target
                    fixed_target = self._fixed_target(fixed, pose)
                    include = fixed_target.goal_mask if fixed_target is not None else None
                    reach = self._reach(g, pose, include=include)
                continue
            if plan.action == Action.MOVE_FORWARD and self._blocked_in_row >= 3:
                # the map says free but the robot keeps bumping: give this target up
                self._blocked_in_row = 0
                if goal_emb is not None and target.mode == Mode.EXPLORE:
                    self.planner.ban(target.key, BanReason.BLOCKED)
                    continue
                return Action.TURN_LEFT, target, target.mode.value
            if plan.action is None:
                if goal_emb is None:
                    if relaxed < levels:
                        relaxed += 1
                        reach = self._reach(g, pose, relaxed=relaxed, include=include)
                        continue
                    if self._clear_marks():
                        relaxed = 0
                        reach = self._reach(g, pose, include=include)
                        continue
                    return None, target, target.mode.value
                self.planner.ban(target.key, BanReason.UNREACHABLE)
                continue
            look = self._cruise_pitch(pose, target.mode == Mode.EXPLORE)
            if look is not None:
                return look, target, target.mode.value
            return plan.action, target, target.mode.value
        return Action.TURN_LEFT, None, "recover"

    def _cruise_pitch(self, pose: Pose2D, exploring: bool) -> Action | None:
        """The look that brings the camera to the pitch to drive at (settings.explore_pitch_rad
        while exploring, level otherwise); None when it is there."""
        want = self.config.settings.explore_pitch_rad if exploring else 0.0
        if pose.pitch_rad < want - LEVEL_PITCH_RAD:
            return Action.LOOK_UP
        if pose.pitch_rad > want + LEVEL_PITCH_RAD:
            return Action.LOOK_DOWN
        return None

    def _initial_look(self, pose: Pose2D) -> Action | None:
        """The look around of a fresh map (settings.initial_scan_turns, then
        initial_floor_scan_turns tilted down), or None once it is done."""
        s = self.config.settings
        k = self.steps - s.initial_scan_turns
        if k < 0:
            return Action.TURN_LEFT
        if k > s.initial_floor_scan_turns or not s.initial_floor_scan_turns:
            return None
        return Action.TURN_LEFT if pose.pitch_rad < -LEVEL_PITCH_RAD else Action.LOOK_DOWN

    def _loosen_map(self) -> bool:
        """One more way out when nothing is reachable: first forget the videos' obstacles
        (a video attached a little off, by its own drift, or out of date, furniture moved,
        puts walls across the way: the robot's own map decides from here), then plan on
        maps that take more depth points per obstacle (the next of stuck_min_hits), then
        let the robot retrace the path it walked (settings.retrace_max_bumps): a doorway
        passable only along that path, its frame clipped on the way in, closed behind the
        robot, and it gave up with half its steps left (seed-8-0-003, `rgb`); False when
        none is left."""
        assert self.grids is not None
        if self.grids.drop_prior_obstacles():
            return True
        if self._stuck < len(self.config.settings.stuck_min_hits):
            self._stuck += 1
            return True
        if not self._retrace and self.config.settings.retrace_max_bumps > 0:
            self._retrace = True
            return True
        return False

    def _reach(
        self,
        g: OccupancyGrids,
        pose: Pose2D,
        relaxed: int = 0,
        include: np.ndarray | None = None,
    ) -> np.ndarray:
        """The robot's reach field on g (relaxed: the k-th of local.relaxed_radii_m for the
        inflation, 0 for the full one), retracing its path once _loosen_map has come to
        that, until settings.retrace_max_bumps bumps are spent on it."""
        retrace = self._retrace and self._retrace_bumps < self.config.settings.retrace_max_bumps
        return self.local.reach_field(g, pose, relaxed=relaxed, include=include, retrace=retrace)

    def _planning_grids(self) -> OccupancyGrids:
        """The map to plan on: the map itself, or once a find() was stuck, a view of it that
        takes more depth points per obstacle cell (settings.stuck_min_hits)."""
        assert self.grids is not None
        if self._stuck:
            return self.grids.with_min_hits(self.config.settings.stuck_min_hits[self._stuck - 1])
        return self.grids

    def _clear_marks(self) -> bool:
        """Recovery when boxed in by collision marks (bumps at a narrow doorway): clear them
        (vision's obstacles stay; fresh bumps mark afresh), at most max_mark_clears times a
        call; False when there were none or the clears are used up."""
        assert self.grids is not None
        if self._mark_clears >= self.config.settings.max_mark_clears:
            return False
        if not self.grids.clear_blocked():
            return False
        self._mark_clears += 1
        return True

    def _fixed_target(
        self, fixed: int | tuple[float, float] | None, pose: Pose2D | None = None
    ) -> Target | None:
        assert self.grids is not None
        if isinstance(fixed, tuple):
            return Target(
                Mode.NAVIGATE,
                TargetKey(TargetKind.POINT),
                disk_mask(self.grids, fixed, 0.25),
                fixed,
                None,
                0.0,
                f"point ({fixed[0]:.2f}, {fixed[1]:.2f})",
            )
        if isinstance(fixed, int):
            o = self.objects.get(fixed)
            if o is None:
                return None
            reach = None
            if pose is not None and self.planner.foot_of(o.id) is not None:
                reach = self._reach(self._planning_grids(), pose)
            return self.planner.target_for(
                self.grids, o, Mode.NAVIGATE, self.local.standable(self.grids), reach
            )
        return None

    def mapped_objects(self) -> Sequence[ObjectSummary]:
        return [ObjectSummary.of(o) for o in self.objects]
