"""preview_video: map a short video of the place into the robot's memory (nothing moves)."""

from __future__ import annotations

import base64
import queue
import threading
from typing import Annotated, Any

import anyio
from mcp.server.mcpserver import Context, MCPServer
from mcp.server.mcpserver.exceptions import ToolError
from mcp_types import CallToolResult, ImageContent, ToolAnnotations
from pydantic import BaseModel, Field

from ranger.session import SessionError, VideoPreviewReport
from tools._common import PoseInfo, log, session_of, structured

DESCRIPTION = """Watch a short video of the place (a walk through it, filmed at about the
robot's camera height) and remember what it shows: the robot does not move.

The video (MP4 / AVI / MOV / MKV, or a folder of images) must be in a folder the server was
started with (--video-dir). Its frames are sub-sampled by motion and mapped with the same
RGB-only geometry and perception as the robot's own camera; the map, objects and keyframes
join the robot's memory once the robot recognises a place the video shows (at once if it
does now, else as it moves). Afterwards find_object goes straight to objects the video saw
and explores less. Several videos of one place accumulate; a video of another place never
attaches. Returns what was read and found and a PNG of the video's map."""


class VideoPreviewInfo(BaseModel):
    """What preview_video read, found and whether it attached."""

    video: str = Field(description="File or folder name.")
    frames_read: int
    frames_used: int = Field(description="Frames kept by motion and mapped.")
    duration_s: float
    keyframes: int
    objects: dict[str, int] = Field(description="Objects found in the video, per label.")
    mapped_area_m2: float = Field(description="Floor area the video mapped, square meters.")
    seconds: float = Field(description="Time the preview took.")
    attached: bool = Field(
        description="True when the video is tied to the robot's map (its objects are usable now)."
    )
    attach_step: int | None = Field(None, description="Robot step count when it attached.")
    video_frame_in_map: PoseInfo | None = Field(
        None, description="Where the video's frame of reference lies in the robot's map."
    )
    warnings: list[str]


async def preview_video(
    path: Annotated[
        str,
        Field(
            description="Video file or image folder, inside an allowed folder (relative paths "
            "are taken from the first one).",
            min_length=1,
            max_length=1024,
        ),
    ],
    ctx: Context[Any],
    camera_height_m: Annotated[
        float | None,
        Field(
            description="Camera height above the floor in the video (default: the robot's).", gt=0
        ),
    ] = None,
    pitch_deg: Annotated[
        float, Field(description="Camera tilt in the video, degrees (up > 0).", ge=-60, le=60)
    ] = 0.0,
    hfov_deg: Annotated[
        float | None,
        Field(
            description="Horizontal field of view of the video's camera (default: the robot's).",
            gt=1,
            lt=179,
        ),
    ] = None,
) -> Annotated[CallToolResult, VideoPreviewInfo]:
    session = session_of(ctx)
    updates: queue.SimpleQueue[tuple[int, int]] = queue.SimpleQueue()
    cancel = threading.Event()
    done = threading.Event()
    box: dict[str, Any] = {}

    def work() -> None:
        try:
            box["result"] = session.preview_video(
                path,
                camera_height_m,
                pitch_deg,
                hfov_deg,
                lambda read, total: updates.put((read, total)),
                cancel,
            )
        except BaseException as err:
            box["error"] = err
        finally:
            done.set()

    async def forward() -> None:
        last = None
        while True:
            try:
                last = updates.get_nowait()
            except queue.Empty:
                break
        if last is not None:
            read, total = last
            await ctx.report_progress(
                read, total or None, f"frame {read}" + (f" of {total}" if total else "")
            )

    threading.Thread(target=work, name="ranger-preview", daemon=True).start()
    try:
        while not done.is_set():
            await anyio.sleep(0.1)
            await forward()
    except BaseException:
        cancel.set()  # nothing is added when the preview stops early
        raise
    err = box.get("error")
    if isinstance(err, SessionError):
        raise ToolError(str(err)) from None
    if err is not None:
        log.error("preview_video failed", exc_info=err)
        raise ToolError(f"preview_video failed: {type(err).__name__}: {err}") from None
    rep: VideoPreviewReport = box["result"]
    info = VideoPreviewInfo(
        video=rep.source,
        frames_read=rep.frames_read,
        frames_used=rep.frames_used,
        duration_s=rep.duration_s,
        keyframes=rep.keyframes,
        objects=rep.objects,
        mapped_area_m2=rep.mapped_area_m2,
        seconds=rep.seconds,
        attached=rep.attached,
        attach_step=rep.attach_step,
        video_frame_in_map=None if rep.transform is None else PoseInfo.of(*rep.transform),
        warnings=list(rep.warnings),
    )
    found = ", ".join(f"{n} {label}" for label, n in list(rep.objects.items())[:8]) or "no objects"
    state = (
        "attached to the robot's map"
        if rep.attached
        else "not attached yet (the robot keeps trying as it moves)"
    )
    text = (
        f"Previewed {rep.source}: {rep.frames_read} frames ({rep.duration_s:.0f} s), "
        f"{rep.frames_used} used, {rep.keyframes} keyframes, {rep.mapped_area_m2:.0f} m^2 mapped, "
        f"found {found}; {state}; took {rep.seconds:.0f} s."
    )
    image = ImageContent(
        type="image", data=base64.b64encode(rep.map_png).decode("ascii"), mime_type="image/png"
    )
    return structured(info, text, image)


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        preview_video,
        title="Preview a video of the place",
        description=DESCRIPTION,
        annotations=ToolAnnotations(
            title="Preview a video of the place",
            read_only_hint=False,
            destructive_hint=False,
            idempotent_hint=False,
            open_world_hint=False,
        ),
    )
