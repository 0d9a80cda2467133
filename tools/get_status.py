"""get_status: pose, steps, map coverage and what is running."""

from __future__ import annotations

from typing import Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp_types import CallToolResult, ToolAnnotations
from pydantic import BaseModel, Field

from tools._common import READ_ONLY, PoseInfo, in_thread, session_of, structured

DESCRIPTION = """Where the robot is and what it knows (read-only): pose, actions taken,
mapped floor area, objects and keyframes in memory, the motion call running (if any) and the
safety limits of this server."""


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
    )
    run = f"running {st.running}" if st.running else "idle"
    where = f" at ({info.pose.x_m:.2f}, {info.pose.y_m:.2f})" if info.pose else ""
    text = (
        f"Robot {run}{where}; {st.steps_total} steps, {st.mapped_area_m2:.1f} m^2 mapped, "
        f"{st.objects} objects, {st.keyframes} keyframes."
    )
    return structured(info, text)


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        get_status,
        title="Robot status",
        description=DESCRIPTION,
        annotations=ToolAnnotations(title="Robot status", **READ_ONLY),
    )
