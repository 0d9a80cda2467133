"""find_object: explore and approach until something matching a free-text query is reached."""

from __future__ import annotations

from typing import Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp_types import CallToolResult, ToolAnnotations
from pydantic import Field

from ranger.navigator import MAX_QUERY_CHARS
from tools._common import MOVES, ConfirmArg, NavigationResult, motion_tool

DESCRIPTION = """Find an object by free-text description and drive the robot to it.

The robot explores autonomously (value map + frontiers), verifies candidate objects and
stops next to the first confident match, within max_steps actions (one action: 0.25 m
forward or a 30 degree turn). Progress is reported while it runs; cancelling the call stops
the robot after its current step and keeps the map. Call list_objects first: if the object is
already mapped, navigate_to is faster."""


async def find_object(
    query: Annotated[
        str,
        Field(
            description="What to find, free text (e.g. 'toilet', 'somewhere to sit').",
            min_length=1,
            max_length=MAX_QUERY_CHARS,
        ),
    ],
    ctx: Context[Any],
    max_steps: Annotated[
        int | None,
        Field(description="Most actions this call may take (default: the server's limit).", ge=1),
    ] = None,
    confirm: ConfirmArg = None,
) -> Annotated[CallToolResult, NavigationResult]:
    return await motion_tool(
        ctx,
        "find_object",
        lambda session, on_event, stop: session.find(query, max_steps, on_event, stop, confirm),
        max_steps,
        "Found",
    )


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        find_object,
        title="Find an object",
        description=DESCRIPTION,
        annotations=ToolAnnotations(title="Find an object", **MOVES),
    )
