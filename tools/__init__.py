"""MCP tools, one module each; `register_all` adds them to a server."""

from __future__ import annotations

from typing import Any

from mcp.server.mcpserver import MCPServer

from tools import (
    find_object,
    get_observation,
    get_status,
    get_value_map,
    list_objects,
    navigate_to,
    preview_video,
    stop,
)

MODULES = (
    find_object,
    navigate_to,
    preview_video,
    list_objects,
    get_value_map,
    get_observation,
    get_status,
    stop,
)


def register_all(server: MCPServer[Any]) -> None:
    for module in MODULES:
        module.register(server)
