"""get_observation: the robot's current camera view as a small JPEG."""

from __future__ import annotations

import base64
from typing import Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp_types import CallToolResult, ImageContent, ToolAnnotations
from pydantic import BaseModel, Field

from tools._common import READ_ONLY, PoseInfo, in_thread, pose_info, session_of, structured

DESCRIPTION = """The robot's latest camera frame as a JPEG (read-only; the view after its
last action), with the pose it was taken from."""


class ObservationInfo(BaseModel):
    width_px: int
    height_px: int
    bytes: int = Field(description="JPEG size.")
    step: int = Field(description="Actions taken since the server started.")
    pose: PoseInfo | None


async def get_observation(
    ctx: Context[Any],
    max_side_px: Annotated[
        int, Field(description="Longest image side in pixels.", ge=16, le=1024)
    ] = 320,
) -> Annotated[CallToolResult, ObservationInfo]:
    session = session_of(ctx)
    jpeg, w, h = await in_thread(session.observation, max_side_px)
    info = ObservationInfo(
        width_px=w,
        height_px=h,
        bytes=len(jpeg),
        step=session.navigator.steps,
        pose=pose_info(session),
    )
    image = ImageContent(
        type="image", data=base64.b64encode(jpeg).decode("ascii"), mime_type="image/jpeg"
    )
    return structured(info, f"Camera view at step {info.step} ({w}x{h} JPEG).", image)


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        get_observation,
        title="Current camera view",
        description=DESCRIPTION,
        annotations=ToolAnnotations(title="Current camera view", **READ_ONLY),
    )
