"""stop: halt the running motion call."""

from __future__ import annotations

from typing import Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp_types import CallToolResult, ToolAnnotations
from pydantic import BaseModel, Field

from tools._common import in_thread, session_of, structured

DESCRIPTION = """Stop the robot: the running find_object / navigate_to ends after its current
action (it returns with stop_reason 'cancelled'); the map is kept. Safe to call any time."""


class StopInfo(BaseModel):
    stopped: str | None = Field(description="The call that was stopped, or None if idle.")


async def stop(ctx: Context[Any]) -> Annotated[CallToolResult, StopInfo]:
    session = session_of(ctx)
    name = await in_thread(session.stop)
    text = f"Stopping {name} after its current action." if name else "Nothing was running."
    return structured(StopInfo(stopped=name), text)


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        stop,
        title="Stop the robot",
        description=DESCRIPTION,
        annotations=ToolAnnotations(
            title="Stop the robot",
            read_only_hint=False,
            destructive_hint=False,
            idempotent_hint=True,
            open_world_hint=True,
        ),
    )
