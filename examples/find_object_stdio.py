"""Find an object through the MCP server, as a Python script would.

Starts the RANGER server as a subprocess over stdio (the built-in simulator), asks what is
mapped, runs find_object with live progress, then saves the value map and the camera view.

    .venv/bin/python examples/find_object_stdio.py --query toilet --scene-seed 1
"""

from __future__ import annotations

import argparse
import base64
import sys
import time
from pathlib import Path

import anyio
from mcp import Client, StdioServerParameters
from mcp_types import CallToolResult, ImageContent, TextContent


def text_of(r: CallToolResult) -> str:
    return " ".join(c.text for c in r.content if isinstance(c, TextContent))


def save_image(r: CallToolResult, path: Path) -> None:
    for c in r.content:
        if isinstance(c, ImageContent):
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_bytes(base64.b64decode(c.data))
            print(f"  saved {path}")


async def main(args: argparse.Namespace) -> int:
    server = StdioServerParameters(
        command=sys.executable,
        args=[
            "-m",
            "server",
            "--scene-seed",
            str(args.scene_seed),
            "--start-seed",
            str(args.start_seed),
            "--max-steps",
            str(args.max_steps),
            "--log-level",
            "WARNING",
            "--rerun",
            args.rerun,
        ],
        cwd=Path(__file__).resolve().parents[1],
    )
    t0 = time.perf_counter()
    async with Client(server) as client:
        tools = [t.name for t in (await client.list_tools()).tools]
        print(f"connected in {time.perf_counter() - t0:.1f} s; tools: {', '.join(tools)}")

        r = await client.call_tool("list_objects", {"query": args.query, "limit": 3})
        print(f"list_objects: {text_of(r)}")

        shown = -10

        async def progress(step: float, total: float | None, message: str | None) -> None:
            nonlocal shown
            if step - shown >= 10:  # progress arrives every step or few steps
                shown = int(step)
                print(f"  [{int(step):3d}/{int(total or 0)}] {message}")

        t1 = time.perf_counter()
        r = await client.call_tool(
            "find_object",
            {"query": args.query, "max_steps": args.max_steps},
            progress_callback=progress,
        )
        if r.is_error:
            print(f"find_object failed: {text_of(r)}")
            return 1
        print(f"find_object ({time.perf_counter() - t1:.0f} s): {text_of(r)}")
        res = r.structured_content or {}

        r = await client.call_tool("get_value_map", {"query": args.query})
        print(f"get_value_map: {text_of(r)}")
        save_image(r, args.out / "value_map.png")
        r = await client.call_tool("get_observation", {"max_side_px": 320})
        save_image(r, args.out / "observation.jpg")
        r = await client.call_tool("get_status", {})
        print(f"get_status: {text_of(r)}")
    return 0 if res.get("found") else 3


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--query", default="toilet", help="what to find (free text)")
    p.add_argument("--scene-seed", type=int, default=1, help="generated apartment")
    p.add_argument("--start-seed", type=int, default=0, help="random start pose")
    p.add_argument("--max-steps", type=int, default=500, help="step limit (Habitat: 500)")
    p.add_argument(
        "--rerun", default="off", help="server's rerun recording: off, save:PATH.rrd, spawn"
    )
    p.add_argument("--out", type=Path, default=Path("out/example"), help="image folder")
    sys.exit(anyio.run(main, p.parse_args()))
