"""navigate_to: go to a mapped object (id or label) or a map point."""

from __future__ import annotations

from typing import Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp_types import CallToolResult, ToolAnnotations
from pydantic import BaseModel, Field, StrictInt

from ranger.navigator import MAX_QUERY_CHARS
from tools._common import MOVES, ConfirmArg, NavigationResult, motion_tool

DESCRIPTION = """Drive the robot to something already on its map: an object id from
list_objects, an object label (the best-matching mapped object), or a map point {x_m, y_m}
in meters. Plans with Fast Marching over the map and goes there within max_steps actions.
Unknown ids, unmatched labels and points outside the map or inside walls are refused
without moving."""


class MapPoint(BaseModel):
    """A point on the map floor, meters (map frame)."""

    x_m: float = Field(description="x, meters.")
    y_m: float = Field(description="y, meters.")


async def navigate_to(
    target: Annotated[
        StrictInt | Annotated[str, Field(min_length=1, max_length=MAX_QUERY_CHARS)] | MapPoint,
        Field(description="Object id (integer), object label (text) or a map point {x_m, y_m}."),
    ],
    ctx: Context[Any],
    max_steps: Annotated[
        int | None,
        Field(description="Most actions this call may take (default: the server's limit).", ge=1),
    ] = None,
    confirm: ConfirmArg = None,
) -> Annotated[CallToolResult, NavigationResult]:
    goal: int | str | tuple[float, float] = (
        (target.x_m, target.y_m) if isinstance(target, MapPoint) else target
    )
    return await motion_tool(
        ctx,
        "navigate_to",
        lambda session, on_event, stop: session.go_to(goal, max_steps, on_event, stop, confirm),
        max_steps,
        "Reached",
    )


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        navigate_to,
        title="Go to a mapped object or point",
        description=DESCRIPTION,
        annotations=ToolAnnotations(title="Go to a mapped object or point", **MOVES),
    )
