"""get_status: pose, steps, map coverage and what is running."""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp_types import CallToolResult, ToolAnnotations
from pydantic import BaseModel, Field

from tools._common import READ_ONLY, PoseInfo, in_thread, session_of, structured

DESCRIPTION = """Where the robot is and what it knows (read-only): pose, actions taken,
mapped floor area, objects and keyframes in memory, the motion call running (if any), the
safety limits of this server and the previewed videos (attached to the map or pending)."""


class VideoState(BaseModel):
    video: str = Field(description="The previewed video.")
    attached: bool = Field(description="True once tied to the robot's map.")
    attach_step: int | None = Field(None, description="Robot step count when it attached.")


class StatusInfo(BaseModel):
    pose: PoseInfo | None = Field(description="Robot pose (None before the first frame).")
    steps_total: int = Field(description="Actions since the server started.")
    mapped_area_m2: float = Field(description="Explored floor area, square meters.")
    objects: int = Field(description="Objects on the map.")
    keyframes: int = Field(description="Keyframes in memory.")
    running: str | None = Field(description="The motion call in progress, if any.")
    motion_calls: int = Field(description="Motion calls made so far.")
    max_steps_per_call: int
    max_motion_calls: int | None
    dry_run: bool = Field(description="True when motion tools only plan.")
    videos: list[VideoState] = Field(
        default_factory=list, description="Previewed videos, attached or still pending."
    )


async def get_status(ctx: Context[Any]) -> Annotated[CallToolResult, StatusInfo]:
    session = session_of(ctx)
    st = await in_thread(session.status)
    info = StatusInfo(
        pose=None if st.pose is None else PoseInfo.of(*st.pose),
        steps_total=st.steps_total,
        mapped_area_m2=st.mapped_area_m2,
        objects=st.objects,
        keyframes=st.keyframes,
        running=st.running,
        motion_calls=st.motion_calls,
        max_steps_per_call=st.limits.max_steps_per_call,
        max_motion_calls=st.limits.max_motion_calls,
        dry_run=st.limits.dry_run,
        videos=[
            VideoState(video=Path(v.source).name, attached=v.attached, attach_step=v.step)
            for v in st.videos
        ],
    )
    run = f"running {st.running}" if st.running else "idle"
    where = f" at ({info.pose.x_m:.2f}, {info.pose.y_m:.2f})" if info.pose else ""
    text = (
        f"Robot {run}{where}; {st.steps_total} steps, {st.mapped_area_m2:.1f} m^2 mapped, "
        f"{st.objects} objects, {st.keyframes} keyframes."
    )
    if st.videos:
        n = sum(v.attached for v in st.videos)
        text += f" Videos: {n} of {len(st.videos)} attached."
    return structured(info, text)


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        get_status,
        title="Robot status",
        description=DESCRIPTION,
        annotations=ToolAnnotations(title="Robot status", **READ_ONLY),
    )
