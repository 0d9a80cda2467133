"""get_value_map: how promising each place on the map is for a query, as an image."""

from __future__ import annotations

import base64
from typing import Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp_types import CallToolResult, ImageContent, ToolAnnotations
from pydantic import BaseModel, Field

from ranger.navigator import MAX_QUERY_CHARS
from tools._common import READ_ONLY, PoseInfo, in_thread, session_of, structured

DESCRIPTION = """The value map for a query (read-only): a PNG (<= 512 px) of the mapped area
coloured by how well each observed place matches the query (bright = promising, grey =
unobserved, dark = obstacles), with the robot (blue), its path and mapped objects (magenta
boxes). Metadata gives the image's extent in meters and the best cells."""


class ValueCell(BaseModel):
    x_m: float
    y_m: float
    value: float = Field(description="Cosine similarity of the place to the query.")


class ValueMapInfo(BaseModel):
    query: str
    width_px: int
    height_px: int
    resolution_m: float = Field(description="Grid cell size, meters.")
    grid_origin_m: tuple[float, float] = Field(description="World (x, y) of the grid corner.")
    bounds_m: tuple[float, float, float, float] = Field(
        description="(x_min, x_max, y_min, y_max) shown; left edge x_min, top edge y_max."
    )
    robot: PoseInfo | None
    top_cells: list[ValueCell] = Field(description="Highest-valued cells, best first.")
    observed_cells: int


async def get_value_map(
    query: Annotated[
        str,
        Field(
            description="Free-text goal to score places for.",
            min_length=1,
            max_length=MAX_QUERY_CHARS,
        ),
    ],
    ctx: Context[Any],
) -> Annotated[CallToolResult, ValueMapInfo]:
    session = session_of(ctx)
    rep = await in_thread(session.value_map, query)
    robot = None if rep.robot_pose is None else PoseInfo.of(*rep.robot_pose)
    info = ValueMapInfo(
        query=query,
        width_px=rep.width_px,
        height_px=rep.height_px,
        resolution_m=rep.resolution_m,
        grid_origin_m=rep.grid_origin_m,
        bounds_m=rep.bounds_m,
        robot=robot,
        top_cells=[ValueCell(x_m=x, y_m=y, value=v) for x, y, v in rep.top_cells],
        observed_cells=rep.observed_cells,
    )
    best = rep.top_cells[0] if rep.top_cells else None
    text = f"Value map for {query!r}: {rep.width_px}x{rep.height_px} px" + (
        f"; best place ({best[0]:.2f}, {best[1]:.2f}) m, value {best[2]:.2f}." if best else "."
    )
    image = ImageContent(
        type="image", data=base64.b64encode(rep.png).decode("ascii"), mime_type="image/png"
    )
    return structured(info, text, image)


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        get_value_map,
        title="Value map for a query",
        description=DESCRIPTION,
        annotations=ToolAnnotations(title="Value map for a query", **READ_ONLY),
    )
