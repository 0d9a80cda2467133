"""MCP prompts that teach a chat assistant how to drive the robot with the tools."""

from __future__ import annotations

from typing import Any

from mcp.server.mcpserver import MCPServer

from prompts import workflows


def register_all(server: MCPServer[Any]) -> None:
    for fn, title, description in workflows.PROMPTS:
        server.prompt(title=title, description=description)(fn)
