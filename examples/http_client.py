"""Talk to a RANGER server over streamable HTTP with a bearer token.

Start the server first (it binds 127.0.0.1 unless told otherwise):

    RANGER_TOKEN=change-me .venv/bin/ranger-mcp --transport http --port 8765

then:

    RANGER_TOKEN=change-me .venv/bin/python examples/http_client.py --query bed
"""

from __future__ import annotations

import argparse
import os
import sys

import anyio
import httpx2
from mcp import Client
from mcp.client.streamable_http import streamable_http_client
from mcp_types import TextContent


async def main(args: argparse.Namespace) -> int:
    token = os.environ.get("RANGER_TOKEN", "")
    headers = {"Authorization": f"Bearer {token}"} if token else {}
    # navigation calls run for minutes: a long read timeout for the event stream
    http = httpx2.AsyncClient(headers=headers, timeout=httpx2.Timeout(30, read=900))
    async with http, Client(streamable_http_client(args.url, http_client=http)) as client:
        r = await client.call_tool("get_status", {})
        print(" ".join(c.text for c in r.content if isinstance(c, TextContent)))

        async def progress(step: float, total: float | None, message: str | None) -> None:
            print(f"  {message}")

        r = await client.call_tool(
            "find_object",
            {"query": args.query, "max_steps": args.max_steps},
            progress_callback=progress,
        )
        print(" ".join(c.text for c in r.content if isinstance(c, TextContent)))
        return 1 if r.is_error else 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--url", default="http://127.0.0.1:8765/mcp")
    p.add_argument("--query", default="bed")
    p.add_argument("--max-steps", type=int, default=300)
    sys.exit(anyio.run(main, p.parse_args()))
