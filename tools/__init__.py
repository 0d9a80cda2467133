"""MCP tools: one module per tool (pydantic models + a thin handler over ranger)."""
