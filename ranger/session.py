"""One robot, many callers: the navigator behind the tool server, with its safety bounds.

A `RobotSession` lets one motion call (find / go_to) run at a time while read-only queries
(objects, value map, status, camera view) keep answering from other threads. Every input is
checked before anything moves: a rejected call leaves the robot and the maps as they were.
"""

from __future__ import annotations

import logging
import math
import secrets
import threading
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from ranger.context.access import VideoAccess, VideoAdapter, VideoInputs
from ranger.context.attach import AttachReport
from ranger.context.preview import PreviewCancelled, attach_prior, build_prior
from ranger.context.video import open_video
from ranger.envs.base import Haltable
from ranger.navigator import (
    MAX_QUERY_CHARS,
    Navigator,
    NavResult,
    ObjectSummary,
    PlanPreview,
    StepEvent,
)
from ranger.viz.maps import (
    crop_bounds_m,
    encode_jpeg,
    encode_png,
    fit_within,
    render_nav_map,
    render_value_map,
)

Target = int | str | tuple[float, float]


class SessionError(ValueError):
    """A request that cannot be carried out as asked (nothing was changed)."""


class BusyError(SessionError):
    """A motion call is already running."""


log = logging.getLogger("ranger.session")


@dataclass(frozen=True)
class SafetyLimits:
    """Bounds a user sets on what callers may make the robot do.

    max_steps_per_call: most actions one motion call may take; max_motion_calls: most motion
    calls over the session's life (None: unbounded); dry_run: motion calls only plan;
    confirm_motion: a motion call first returns its plan and a token, and moves only when
    called again with the same arguments and that token (valid confirm_ttl_s, once)."""

    max_steps_per_call: int = 500
    max_motion_calls: int | None = None
    dry_run: bool = False
    confirm_motion: bool = False
    confirm_ttl_s: float = 120.0

    def __post_init__(self) -> None:
        if self.max_steps_per_call < 1:
            raise ValueError(f"max_steps_per_call must be >= 1, got {self.max_steps_per_call}")
        if self.max_motion_calls is not None and self.max_motion_calls < 0:
            raise ValueError(f"max_motion_calls must be >= 0, got {self.max_motion_calls}")


@dataclass(frozen=True)
class ConfirmationRequest:
    """A gated motion call's answer: what it would do, and the token that lets it move."""

    preview: PlanPreview
    token: str
    expires_in_s: float


@dataclass(frozen=True)
class ObjectReport:
    """A mapped object as callers see it: meters in the map frame, similarity to a query."""

    id: int
    label: str
    confidence: float
    position_m: tuple[float, float, float]
    size_m: tuple[float, float, float]
    observations: int
    distance_m: float | None
    similarity: float | None
    contact_range_m: float | None = None


@dataclass(frozen=True)
class ValueMapReport:
    """A value map image (PNG, <= 512 px a side) and what is needed to read it.

    bounds_m: (x_min, x_max, y_min, y_max) shown by the image (+y up); top_cells: the best
    cells as (x_m, y_m, value), highest first."""

    png: bytes
    width_px: int
    height_px: int
    resolution_m: float
    grid_origin_m: tuple[float, float]
    bounds_m: tuple[float, float, float, float]
    robot_pose: tuple[float, float, float] | None
    top_cells: tuple[tuple[float, float, float], ...]
    observed_cells: int


@dataclass(frozen=True)
class StatusReport:
    """Where the robot is (x_m, y_m, yaw_rad), what it has mapped, what is running and the
    previewed videos (attached or still pending)."""

    pose: tuple[float, float, float] | None
    steps_total: int
    mapped_area_m2: float
    objects: int
    keyframes: int
    running: str | None
    motion_calls: int
    limits: SafetyLimits
    videos: tuple[AttachReport, ...] = ()


@dataclass(frozen=True)
class VideoPreviewReport:
    """What preview_video read and mapped, and whether it attached to the robot's map
    (transform: x m, y m, yaw rad of the video's frame in the map's); map_png: the video's
    own map (obstacles, explored area, its camera path, objects)."""

    source: str
    frames_read: int
    frames_used: int
    duration_s: float
    keyframes: int
    objects: dict[str, int]
    mapped_area_m2: float
    seconds: float
    attached: bool
    attach_step: int | None
    transform: tuple[float, float, float] | None
    warnings: tuple[str, ...]
    map_png: bytes


class RobotSession:
    """The navigator of one robot shared by concurrent callers. videos: which folders
    preview_video may read (none by default); video_adapter: what a video needs on this
    robot (the simulator's stand-in perception), None for model perception."""

    def __init__(
        self,
        navigator: Navigator,
        limits: SafetyLimits | None = None,
        videos: VideoAccess | None = None,
        video_adapter: VideoAdapter | None = None,
    ) -> None:
        self.navigator = navigator
        self.limits = limits or SafetyLimits()
        self.videos = videos or VideoAccess()
        self._video_adapter = video_adapter
        self._previewing = threading.Lock()
        self._motion = threading.Lock()
        self._running: str | None = None
        self._cancel: threading.Event | None = None
        self._calls = 0
        self._tokens: dict[str, tuple[str, float]] = {}
        self._listener: Callable[[StepEvent], None] | None = None
        navigator.subscribe(self._forward)

    @property
    def motion_calls(self) -> int:
        """Motion calls counted against max_motion_calls so far."""
        return self._calls

    def _forward(self, event: StepEvent) -> None:
        listener = self._listener
        if listener is not None:
            listener(event)

    # -- motion ------------------------------------------------------------------------------
    @contextmanager
    def _motion_call(
        self,
        name: str,
        on_event: Callable[[StepEvent], None] | None,
        cancel: threading.Event | None = None,
    ) -> Iterator[threading.Event]:
        if not self._motion.acquire(blocking=False):
            running = self._running or "another motion call"
            raise BusyError(
                f"{running} is still running; wait for it or call stop first "
                "(one motion call at a time)"
            )
        try:
            event = cancel or threading.Event()
            self._cancel = event
            self._running = name
            self._listener = on_event
            yield event
        finally:
            self._halt()
            self._listener = None
            self._running = None
            self._cancel = None
            self._motion.release()

    def _check_steps(self, max_steps: int | None) -> int:
        lim = self.limits.max_steps_per_call
        if max_steps is None:
            return lim
        if max_steps < 1:
            raise SessionError(f"max_steps must be at least 1, got {max_steps}")
        if max_steps > lim:
            raise SessionError(f"max_steps {max_steps} is over this server's limit of {lim}")
        return max_steps

    def _held(
        self, call: str, confirm: str | None, preview: Callable[[], PlanPreview]
    ) -> PlanPreview | ConfirmationRequest | None:
        """What a motion call answers instead of moving: its plan in dry-run mode, a
        confirmation request while its token is missing or wrong; None when it may move
        (it is then counted against max_motion_calls)."""
        if self.limits.dry_run:
            return preview()
        if not self._confirmed(call, confirm):
            return self._ask(call, preview())
        self._count_call()
        return None

    def _confirmed(self, call: str, token: str | None) -> bool:
        """Whether this call may move: no gate, or the token issued for this very call
        (same arguments), unexpired; a token works once."""
        if not self.limits.confirm_motion:
            return True
        now = time.monotonic()
        self._tokens = {k: v for k, v in self._tokens.items() if v[1] > now}
        issued = self._tokens.get(call)
        if (
            token is None
            or issued is None
            or not secrets.compare_digest(issued[0].encode(), token.encode())
        ):
            return False
        del self._tokens[call]
        return True

    def _ask(self, call: str, preview: PlanPreview) -> ConfirmationRequest:
        """The plan and this call's token (the one already issued while it is valid, so a
        repeated ask or a wrong token does not void what a person was shown)."""
        now = time.monotonic()
        issued = self._tokens.get(call)
        if issued is None or issued[1] <= now:
            issued = (secrets.token_urlsafe(9), now + self.limits.confirm_ttl_s)
            self._tokens[call] = issued
        return ConfirmationRequest(preview, issued[0], issued[1] - now)

    def _count_call(self) -> None:
        cap = self.limits.max_motion_calls
        if cap is not None and self._calls >= cap:
            raise SessionError(f"this server allows {cap} motion calls and all were used")
        self._calls += 1
        # the robot is about to move: plans shown before no longer hold
        self._tokens.clear()

    def find(
        self,
        query: str,
        max_steps: int | None = None,
        on_event: Callable[[StepEvent], None] | None = None,
        cancel: threading.Event | None = None,
        confirm: str | None = None,
    ) -> NavResult | PlanPreview | ConfirmationRequest:
        """Explore and approach until the query is found (a PlanPreview in dry-run mode, a
        ConfirmationRequest when motion must be confirmed and confirm is not its token).

        cancel: this call's own stop event; once set (before or during the call) no further
        action is taken."""
        query = check_query(query)
        steps = self._check_steps(max_steps)
        name = f"find_object({query!r})"
        with self._motion_call(name, on_event, cancel) as stop:
            held = self._held(
                f"{name}, {max_steps}", confirm, lambda: self.navigator.preview(query=query)
            )
            if held is not None:
                return held
            return self.navigator.find(query, steps, stop)

    def go_to(
        self,
        target: Target,
        max_steps: int | None = None,
        on_event: Callable[[StepEvent], None] | None = None,
        cancel: threading.Event | None = None,
        confirm: str | None = None,
    ) -> NavResult | PlanPreview | ConfirmationRequest:
        """Go to an object id, a label or a map point (a PlanPreview in dry-run mode, a
        ConfirmationRequest as for find)."""
        steps = self._check_steps(max_steps)
        if isinstance(target, str):
            target = check_query(target)
        name = f"navigate_to({target!r})"
        with self._motion_call(name, on_event, cancel) as stop:
            self._check_target(target)
            held = self._held(
                f"{name}, {max_steps}", confirm, lambda: self.navigator.preview(target=target)
            )
            if held is not None:
                return held
            try:
                return self.navigator.go_to(target, steps, stop)
            except ValueError as err:
                raise SessionError(str(err)) from None

    def _check_target(self, target: Target) -> None:
        nav = self.navigator
        with nav.lock:
            if isinstance(target, tuple):
                self._check_point(*target)
            elif isinstance(target, int):
                if nav.objects.get(target) is None:
                    known = sorted(o.id for o in nav.objects)
                    raise SessionError(
                        f"no mapped object has id {target}"
                        + (f" (known ids: {known[:20]})" if known else " (nothing is mapped yet)")
                    )
            else:
                try:
                    nav.resolve_target(target)
                except ValueError as err:
                    raise SessionError(f"{err}; call list_objects to see what is mapped") from None

    def _check_point(self, x_m: float, y_m: float) -> None:
        g = self.navigator.grids
        if not (math.isfinite(x_m) and math.isfinite(y_m)):
            raise SessionError(f"the point ({x_m}, {y_m}) is not a finite position")
        if g is None:
            raise SessionError("nothing is mapped yet; call find_object to explore first")
        h, w = g.shape
        size_y, size_x = h * g.config.resolution_m, w * g.config.resolution_m
        # checked in meters first: a huge coordinate (1e308) overflows the cell index
        on_grid = 0.0 <= x_m - g.origin_xy[0] < size_x and 0.0 <= y_m - g.origin_xy[1] < size_y
        r, c = g.to_cell(x_m, y_m) if on_grid else (-1, -1)
        if not (0 <= r < h and 0 <= c < w) or not (
            g.explored[r, c] or g.known_free[r, c] or g.prior_seen[r, c]
        ):
            x0, x1, y0, y1 = crop_bounds_m(g)
            raise SessionError(
                f"the point ({x_m:.5g}, {y_m:.5g}) m is outside the mapped area (map images "
                f"span x {x0:.2f}..{x1:.2f}, y {y0:.2f}..{y1:.2f}; see get_value_map)"
            )
        radius = self.navigator.config.local.radius_m
        if g.obstacle[r, c] or g.clearance_m()[r, c] < radius:
            raise SessionError(
                f"the point ({x_m:.2f}, {y_m:.2f}) m is inside or against a wall or obstacle "
                f"(the robot needs {radius:.2f} m clearance)"
            )

    def stop(self) -> str | None:
        """Stop the running motion call after its current step; returns its name, if any."""
        running, cancel = self._running, self._cancel
        if cancel is not None:
            cancel.set()
        return running

    def shutdown(self, timeout_s: float | None = None) -> bool:
        """Stop any motion call and wait until the robot is idle; False on timeout."""
        self.stop()
        if not self._motion.acquire(timeout=-1 if timeout_s is None else timeout_s):
            return False
        try:
            self._halt()
        finally:
            self._motion.release()
        return True

    def _halt(self) -> None:
        env = self.navigator.env
        if not isinstance(env, Haltable):
            return
        # a real robot is brought to rest whenever a call ends: done, cancelled, failed or
        # shut down (the simulator always ends a step at rest); this must never raise, or
        # the motion lock would stay taken
        try:
            ok = env.halt()
        except Exception as err:
            ok = False
            log.error("sending stop to the robot failed: %s", err)
        if not ok:
            log.error("the robot did not confirm stop: check it is at rest")

    # -- contextual video --------------------------------------------------------------------
    def preview_video(
        self,
        path: str,
        camera_height_m: float | None = None,
        pitch_deg: float = 0.0,
        hfov_deg: float | None = None,
        on_progress: Callable[[int, int], None] | None = None,
        cancel: threading.Event | None = None,
    ) -> VideoPreviewReport:
        """Map a video of the place into the robot's memory (nothing moves). The whole video
        is read and mapped before anything is added: any error leaves the memory as it was.
        One preview at a time; motion calls may run meanwhile."""
        if not self._previewing.acquire(blocking=False):
            raise BusyError("another preview_video is still running; wait for it")
        try:
            try:
                real = self.videos.resolve(path)
                stream = open_video(real, self.videos.video)
                inputs = (
                    self._video_adapter.inputs(stream)
                    if self._video_adapter is not None
                    else VideoInputs()
                )
                prior = build_prior(
                    self.navigator,
                    stream,
                    inputs.frames,
                    inputs.geometry,
                    inputs.perception,
                    camera_height_m,
                    pitch_deg,
                    hfov_deg,
                    on_progress,
                    cancel,
                )
            except (ValueError, PreviewCancelled) as err:  # VideoError is a ValueError
                raise SessionError(f"{err} (the memory is unchanged)") from None
            # looking (when nothing has been seen yet) must not race a starting motion call;
            # when one runs, the robot's next frames attach the video instead
            if self._motion.acquire(blocking=False):
                try:
                    result = attach_prior(self.navigator, prior)
                finally:
                    self._motion.release()
            else:
                result = attach_prior(self.navigator, prior, look=False)
        finally:
            self._previewing.release()
        png = encode_png(render_nav_map(prior.grids, prior.trajectory, list(prior.objects)))
        return VideoPreviewReport(
            real.name,
            prior.frames_read,
            prior.frames_used,
            round(prior.duration_s, 2),
            len(prior.keyframes),
            prior.objects_per_label(),
            round(prior.mapped_area_m2, 2),
            round(prior.seconds, 2),
            result.attach.attached,
            result.attach.step,
            None if result.attach.transform is None else _pose(*result.attach.transform),
            result.warnings,
            png,
        )

    # -- read-only ---------------------------------------------------------------------------
    def objects(
        self, query: str | None = None, min_confidence: float = 0.0, limit: int = 20
    ) -> tuple[list[ObjectReport], int]:
        """Mapped objects, by similarity to the query when given, else by confidence, and
        how many objects are mapped in all (one snapshot)."""
        if not 0.0 <= min_confidence <= 1.0:
            raise SessionError(f"min_confidence must be within 0..1, got {min_confidence}")
        if limit < 1:
            raise SessionError(f"limit must be at least 1, got {limit}")
        nav = self.navigator
        emb = nav.embedder.embed_texts([check_query(query)])[0] if query is not None else None
        with nav.lock:
            pose = nav.pose
            total = len(nav.objects)
            out = []
            for o in nav.objects:
                if o.confidence < min_confidence:
                    continue
                s = ObjectSummary.of(o)
                out.append(
                    ObjectReport(
                        s.id,
                        s.label,
                        round(s.confidence, 4),
                        _r3(s.position),
                        _r3(s.size),
                        s.observations,
                        None if pose is None else round(o.distance_xy_m(pose.x_m, pose.y_m), 3),
                        None if emb is None else round(float(o.feature @ emb), 4),
                        None if s.contact_range_m is None else round(s.contact_range_m, 2),
                    )
                )
        if emb is not None:
            out.sort(key=lambda r: (-(r.similarity or 0.0), -r.confidence))
        else:
            out.sort(key=lambda r: (-r.confidence, r.id))
        return out[:limit], total

    def value_map(self, query: str, top_k: int = 5) -> ValueMapReport:
        """The value map of a free-text goal over what is mapped now (nothing moves)."""
        nav = self.navigator
        query = check_query(query)
        if top_k < 1:
            raise SessionError(f"top_k must be >= 1, got {top_k}")
        with nav.lock:
            values = nav.value_map(query)
            g = nav.grids
            if values is None or g is None:
                raise SessionError("nothing is mapped yet; there is no value map to show")
            img = render_value_map(g, values, nav.trajectory, list(nav.objects))
            bounds = crop_bounds_m(g)
            pose = nav.pose
        finite = np.isfinite(values)
        top: list[tuple[float, float, float]] = []
        if finite.any():
            flat = np.where(finite, values, -np.inf).ravel()
            k = min(top_k, int(finite.sum()))
            idx = np.argpartition(-flat, k - 1)[:k]
            idx = idx[np.argsort(-flat[idx])]
            rows, cols = np.unravel_index(idx, values.shape)
            xy = g.cells_to_world(np.stack([rows, cols], 1))
            top = [
                (round(float(x), 3), round(float(y), 3), round(float(flat[i]), 4))
                for (x, y), i in zip(xy, idx, strict=True)
            ]
        return ValueMapReport(
            encode_png(img),
            int(img.shape[1]),
            int(img.shape[0]),
            g.config.resolution_m,
            (float(g.origin_xy[0]), float(g.origin_xy[1])),
            tuple(round(float(b), 3) for b in bounds),  # type: ignore[arg-type]
            None if pose is None else _pose(pose.x_m, pose.y_m, pose.yaw_rad),
            tuple(top),
            int(finite.sum()),
        )

    def nav_map_png(self) -> bytes | None:
        """PNG of the obstacle / explored / frontier map with the path and objects (None
        before the first frame)."""
        nav = self.navigator
        with nav.lock:
            if nav.grids is None:
                return None
            return encode_png(render_nav_map(nav.grids, nav.trajectory, list(nav.objects)))

    def observation(self, max_side_px: int = 320) -> tuple[bytes, int, int]:
        """The latest camera frame as a JPEG (the robot's view at its last step), with its
        width and height in pixels."""
        if not 16 <= max_side_px <= 1024:
            raise SessionError(f"max_side_px must be within 16..1024, got {max_side_px}")
        frame = self.navigator.last_frame
        if frame is None:
            # nothing has looked yet; looking does not move the robot, but it must not race a
            # motion call that is starting
            if not self._motion.acquire(blocking=False):
                raise SessionError("no camera frame yet; a motion call is starting, try again")
            try:
                frame = self.navigator.env.observe()
            finally:
                self._motion.release()
        jpeg = encode_jpeg(frame.rgb, max_side_px)
        w, h, _ = fit_within(frame.width, frame.height, max_side_px)
        return jpeg, w, h

    def status(self) -> StatusReport:
        nav = self.navigator
        with nav.lock:
            pose = nav.pose
            area = nav.grids.explored_area_m2() if nav.grids is not None else 0.0
            return StatusReport(
                None if pose is None else _pose(pose.x_m, pose.y_m, pose.yaw_rad),
                nav.steps,
                round(area, 2),
                len(nav.objects),
                len(nav.memory),
                self._running,
                self._calls,
                self.limits,
                nav.attachments,
            )


def check_query(query: str) -> str:
    """The stripped query, or SessionError when it is empty or too long."""
    q = query.strip()
    if not q:
        raise SessionError("the query is empty; say what to look for, e.g. 'the toilet'")
    if len(q) > MAX_QUERY_CHARS:
        raise SessionError(f"the query is {len(q)} characters long; at most {MAX_QUERY_CHARS}")
    return q


def _r3(v: Sequence[float]) -> tuple[float, float, float]:
    return (round(float(v[0]), 3), round(float(v[1]), 3), round(float(v[2]), 3))


def _pose(x: float, y: float, yaw: float) -> tuple[float, float, float]:
    return (round(x, 3), round(y, 3), round(yaw, 4))
