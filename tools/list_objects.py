"""list_objects: what is on the map, without moving."""

from __future__ import annotations

from typing import Annotated, Any

from mcp.server.mcpserver import Context, MCPServer
from mcp_types import CallToolResult, ToolAnnotations
from pydantic import BaseModel, Field

from ranger.navigator import MAX_QUERY_CHARS
from tools._common import READ_ONLY, ObjectInfo, in_thread, session_of, structured

DESCRIPTION = """List the objects the robot has mapped so far (read-only, nothing moves):
id, label, confidence, position and size in meters, observations and distance from the robot.
With a query, each object's similarity to it is given and the list is sorted by it."""


class ObjectList(BaseModel):
    objects: list[ObjectInfo] = Field(description="Mapped objects, best first.")
    total_mapped: int = Field(description="Objects on the map before filtering.")
    query: str | None = None


async def list_objects(
    ctx: Context[Any],
    query: Annotated[
        str | None,
        Field(
            description="Optional free text to rank objects by (e.g. 'bed').",
            min_length=1,
            max_length=MAX_QUERY_CHARS,
        ),
    ] = None,
    min_confidence: Annotated[
        float, Field(description="Drop objects below this detection confidence.", ge=0, le=1)
    ] = 0.0,
    limit: Annotated[int, Field(description="Most objects returned.", ge=1, le=500)] = 20,
) -> Annotated[CallToolResult, ObjectList]:
    session = session_of(ctx)
    reports, total = await in_thread(session.objects, query, min_confidence, limit)
    out = ObjectList(objects=[ObjectInfo.of(r) for r in reports], total_mapped=total, query=query)
    if not reports:
        text = "Nothing mapped yet." if total == 0 else "No mapped object passes the filter."
    else:
        best = reports[0]
        sim = f", similarity {best.similarity:.2f}" if best.similarity is not None else ""
        text = (
            f"{len(reports)} of {total} mapped objects; first: {best.label} (id {best.id}, "
            f"confidence {best.confidence:.2f}{sim}) at ({best.position_m[0]:.2f}, "
            f"{best.position_m[1]:.2f}) m."
        )
    return structured(out, text)


def register(server: MCPServer[Any]) -> None:
    server.add_tool(
        list_objects,
        title="List mapped objects",
        description=DESCRIPTION,
        annotations=ToolAnnotations(title="List mapped objects", **READ_ONLY),
    )
