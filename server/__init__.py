"""MCP server assembly, settings and transports."""
