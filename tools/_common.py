"""What every tool module shares: the session lookup, worker threads, progress, result models."""

from __future__ import annotations

import logging
import math
import queue
import threading
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from types import MappingProxyType
from typing import Annotated, Any, TypeVar

import anyio
from mcp.server.mcpserver import Context
from mcp.server.mcpserver.exceptions import ToolError
from mcp_types import CallToolResult, TextContent
from pydantic import BaseModel, Field

from ranger.fileio import write_atomic
from ranger.navigator import NavResult, PlanPreview, StepEvent
from ranger.session import ConfirmationRequest, ObjectReport, RobotSession, SessionError

R = TypeVar("R")
log = logging.getLogger("ranger.server")

#: the motion tools' optional confirmation token (see SafetyLimits.confirm_motion)
ConfirmArg = Annotated[
    str | None,
    Field(
        description="The confirmation_token of a needs_confirmation answer to this same call "
        "(only when the server asks for confirmation before moving).",
        max_length=64,
    ),
]

READ_ONLY = MappingProxyType(
    {"read_only_hint": True, "destructive_hint": False, "open_world_hint": False}
)
MOVES = MappingProxyType(
    {"read_only_hint": False, "destructive_hint": False, "idempotent_hint": False}
)


@dataclass(frozen=True)
class AppState:
    """What the server's lifespan hands to every tool: the robot session and the folder
    where each motion call leaves its map (None: keep nothing on disk)."""

    session: RobotSession
    output_dir: Path | None = None


def save_map(ctx: Context[Any], tool: str, out: object) -> str | None:
    """Write the navigation map after a motion call (atomically); returns the file's path.
    Dry runs write nothing; a disk error is logged, never allowed to lose the result."""
    state = ctx.request_context.lifespan_context
    if (
        not isinstance(state, AppState)
        or state.output_dir is None
        or isinstance(out, PlanPreview | ConfirmationRequest)
    ):
        return None
    try:
        return _write_map(state, tool)
    except Exception as err:  # a disk or an encoding error: the motion's result must survive
        log.warning("could not save the map to %s: %s", state.output_dir, err)
        return None


def _write_map(state: AppState, tool: str) -> str | None:
    assert state.output_dir is not None
    png = state.session.nav_map_png()
    if png is None:
        return None
    state.output_dir.mkdir(parents=True, exist_ok=True)
    path = (
        state.output_dir
        / f"{tool}_{state.session.status().motion_calls:04d}_step{state.session.navigator.steps:05d}.png"
    )
    write_atomic(path, png)
    return str(path)


def session_of(ctx: Context[Any]) -> RobotSession:
    state = ctx.request_context.lifespan_context
    if not isinstance(state, AppState):
        raise ToolError("the server is not set up (no robot session)")
    return state.session


async def in_thread(fn: Callable[..., R], *args: Any) -> R:
    """Run fn off the event loop (it may wait for a navigation step to finish), mapping
    rejected requests to tool errors."""
    try:
        return await anyio.to_thread.run_sync(partial(fn, *args))
    except SessionError as err:
        raise ToolError(str(err)) from None


async def run_motion(
    ctx: Context[Any],
    start: Callable[[Callable[[StepEvent], None], threading.Event], R],
    max_steps: int,
) -> R:
    """Run a motion call in a worker thread, forward progress, and stop it when cancelled.

    The call gets its own stop event. Cancellation (the client's notifications/cancelled,
    or the server shutting down) sets it and then waits, however long the current action
    takes, until the worker has returned: no action is sent after this returns, and the map
    built so far is kept."""
    events: queue.SimpleQueue[StepEvent] = queue.SimpleQueue()
    stop = threading.Event()
    done = threading.Event()
    box: dict[str, Any] = {}

    def work() -> None:
        try:
            box["result"] = start(events.put, stop)
        except BaseException as err:
            box["error"] = err
        finally:
            done.set()

    async def forward_progress() -> None:
        last = None
        while True:
            try:
                last = events.get_nowait()
            except queue.Empty:
                break
        if last is not None:
            await ctx.report_progress(last.step_in_call, max_steps, progress_message(last))

    threading.Thread(target=work, name="ranger-motion", daemon=True).start()
    try:
        while not done.is_set():
            await anyio.sleep(0.05)
            await forward_progress()
        await forward_progress()
    except BaseException:
        stop.set()
        with anyio.CancelScope(shield=True):
            while not await anyio.to_thread.run_sync(done.wait, 30.0):
                log.warning("waiting for the current action to finish before stopping")
        raise
    if "error" in box:
        err = box["error"]
        if isinstance(err, SessionError):
            raise ToolError(str(err)) from None
        log.error("motion call failed", exc_info=err)
        raise ToolError(
            f"the robot stopped: {type(err).__name__}: {err} (the map so far is kept; "
            "get_status shows where it is)"
        ) from None
    return box["result"]


def progress_message(ev: StepEvent) -> str:
    where = f" at ({ev.pose.x_m:.2f}, {ev.pose.y_m:.2f})"
    goal = f" -> {ev.target}" if ev.target else ""
    return f"step {ev.step_in_call}: {ev.mode} {ev.action.value}{where}{goal}"


# -- result models ---------------------------------------------------------------------------
class ObjectInfo(BaseModel):
    """A mapped object."""

    id: int = Field(description="Object id in the map (use it with navigate_to).")
    label: str = Field(description="Most frequent detected label.")
    confidence: float = Field(description="Highest detection score seen, 0..1.")
    position_m: tuple[float, float, float] = Field(
        description="Centre (x, y, z) in meters, map frame (z up, origin where mapping began)."
    )
    size_m: tuple[float, float, float] = Field(description="Bounding-box extent in meters.")
    observations: int = Field(description="Detections fused into this object.")
    distance_m: float | None = Field(
        None, description="Horizontal distance from the robot to the object's nearest point."
    )
    similarity: float | None = Field(
        None, description="Cosine similarity of the object's feature to the query (-1..1)."
    )
    floor_contact_range_m: float | None = Field(
        None,
        description="Set when the position is only estimated from where the object meets the "
        "floor (no depth yet), seen from this range in meters; its error is about a tenth "
        "of it. None: placed by depth.",
    )

    @classmethod
    def of(cls, r: ObjectReport) -> ObjectInfo:
        return cls(
            id=r.id,
            label=r.label,
            confidence=r.confidence,
            position_m=r.position_m,
            size_m=r.size_m,
            observations=r.observations,
            distance_m=r.distance_m,
            similarity=r.similarity,
            floor_contact_range_m=r.contact_range_m,
        )


class PoseInfo(BaseModel):
    x_m: float = Field(description="Position x, meters (map frame).")
    y_m: float = Field(description="Position y, meters (map frame).")
    yaw_deg: float = Field(description="Heading, degrees counter-clockwise from +x.")

    @classmethod
    def of(cls, x_m: float, y_m: float, yaw_rad: float) -> PoseInfo:
        return cls(x_m=round(x_m, 3), y_m=round(y_m, 3), yaw_deg=round(math.degrees(yaw_rad), 1))


class PlanInfo(BaseModel):
    """What a dry run would head for."""

    mode: str = Field(description="goal, verify, explore, navigate or none.")
    target: str = Field(description="What the planner chose.")
    target_xy_m: tuple[float, float] | None = Field(description="Target position, meters.")
    distance_m: float | None = Field(description="Travel distance on the current map, meters.")
    reachable: bool


class NavigationResult(BaseModel):
    """The outcome of find_object / navigate_to."""

    found: bool = Field(description="True when the robot stopped at the target.")
    stop_reason: str = Field(
        description="reached, not_found, step_limit, unreachable, cancelled, dry_run or "
        "needs_confirmation (call again with the same arguments and confirm=confirmation_token)."
    )
    object: ObjectInfo | None = Field(None, description="The object reached, if any.")
    distance_m: float | None = Field(
        None, description="Estimated distance from the robot to the object, meters."
    )
    steps: int = Field(description="Actions taken by this call.")
    path_length_m: float = Field(description="Distance walked by this call, meters.")
    pose: PoseInfo | None = Field(None, description="Robot pose after the call.")
    dry_run: bool = Field(False, description="True when the server only planned (no motion).")
    plan: PlanInfo | None = Field(
        None, description="Dry runs and confirmation requests: what the robot would do."
    )
    confirmation_token: str | None = Field(
        None, description="Pass as confirm, with the same arguments, to let this call move."
    )
    map_file: str | None = Field(
        None, description="PNG of the robot's map after this call, on the server's disk."
    )


def pose_info(session: RobotSession) -> PoseInfo | None:
    p = session.navigator.pose
    return None if p is None else PoseInfo.of(p.x_m, p.y_m, p.yaw_rad)


async def motion_tool(
    ctx: Context[Any],
    tool: str,
    call: Callable[
        [RobotSession, Callable[[StepEvent], None], threading.Event],
        NavResult | PlanPreview | ConfirmationRequest,
    ],
    max_steps: int | None,
    verb: str,
) -> CallToolResult:
    """What find_object and navigate_to share: run the call with progress and cancellation,
    leave the map on disk, build the result."""
    session = session_of(ctx)
    out = await run_motion(
        ctx,
        lambda on_event, stop: call(session, on_event, stop),
        max_steps or session.limits.max_steps_per_call,
    )
    map_file = await in_thread(save_map, ctx, tool, out)
    return navigation_result(session, out, verb, map_file, tool)


def navigation_result(
    session: RobotSession,
    out: NavResult | PlanPreview | ConfirmationRequest,
    verb: str,
    map_file: str | None = None,
    tool: str = "the tool",
) -> CallToolResult:
    """Structured result plus one line for a person to read."""
    pose = pose_info(session)
    if isinstance(out, PlanPreview | ConfirmationRequest):
        p = out if isinstance(out, PlanPreview) else out.preview
        gated = isinstance(out, ConfirmationRequest)
        plan = PlanInfo(
            mode=p.mode,
            target=p.target,
            target_xy_m=p.target_xy,
            distance_m=None if p.distance_m is None else round(p.distance_m, 2),
            reachable=p.reachable,
        )
        res = NavigationResult(
            found=False,
            stop_reason="needs_confirmation" if gated else "dry_run",
            steps=0,
            path_length_m=0.0,
            pose=pose,
            dry_run=not gated,
            plan=plan,
            confirmation_token=out.token if isinstance(out, ConfirmationRequest) else None,
        )
        dist = f", {p.distance_m:.1f} m away" if p.distance_m is not None else ""
        head = "Not moved yet" if gated else "Dry run (the robot did not move)"
        if p.target_xy is None:  # nothing to head for
            text = f"{head}: nothing reachable to head for."
        else:
            text = f"{head}: would head for {p.target} ({p.mode}){dist}."
        if isinstance(out, ConfirmationRequest):
            text += (
                f" To move, call {tool} again with the same arguments and "
                f"confirm={out.token!r} (valid {out.expires_in_s:.0f} s)."
            )
        return structured(res, text)
    obj = None
    if out.object is not None:
        o = out.object
        obj = ObjectInfo(
            id=o.id,
            label=o.label,
            confidence=round(o.confidence, 4),
            position_m=tuple(round(v, 3) for v in o.position),
            size_m=tuple(round(v, 3) for v in o.size),
            observations=o.observations,
            distance_m=None if out.distance_m is None else round(out.distance_m, 3),
            floor_contact_range_m=None
            if o.contact_range_m is None
            else round(o.contact_range_m, 2),
        )
    res = NavigationResult(
        found=out.found,
        stop_reason=out.reason.value,
        object=obj,
        distance_m=None if out.distance_m is None else round(out.distance_m, 3),
        steps=out.steps,
        path_length_m=round(out.path_length_m, 2),
        pose=pose,
        map_file=map_file,
    )
    walked = f"{out.steps} steps, {out.path_length_m:.1f} m walked"
    if out.found and obj is not None:
        x, y, _ = obj.position_m
        text = (
            f"{verb} {obj.label} (id {obj.id}, confidence {obj.confidence:.2f}) at "
            f"({x:.2f}, {y:.2f}) m, {out.distance_m or 0.0:.2f} m from the robot; {walked}."
        )
    elif out.found:
        text = f"Arrived; {walked}."
    else:
        text = f"Not reached ({out.reason.value.replace('_', ' ')}); {walked}."
    return structured(res, text)


def structured(model: BaseModel, text: str, *extra: Any) -> CallToolResult:
    """A result with the model as structured content, a text line and extra content blocks."""
    return CallToolResult(
        content=[*extra, TextContent(type="text", text=text)],
        structured_content=model.model_dump(mode="json"),
    )
