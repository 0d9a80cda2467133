"""Latency of the read-only tools on a mapped scene, through the SDK's in-memory client.

    .venv/bin/python -m server.bench --scene-seed 0 --map-steps 300 --calls 50

Maps the apartment with one find_object call, then times each read-only tool; prints a
table of median / p90 milliseconds. Perception is the simulator's semantic sensor.
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings
from typing import Any

import anyio
from mcp import Client

from server.app import build_server
from server.settings import ServerSettings

CALLS: tuple[tuple[str, dict[str, Any]], ...] = (
    ("get_status", {}),
    ("list_objects", {}),
    ("list_objects", {"query": "somewhere to sit"}),
    ("get_value_map", {"query": "toilet"}),
    ("get_observation", {}),
)


async def run(args: argparse.Namespace) -> None:
    settings = ServerSettings(
        scene_seed=args.scene_seed, width=args.width, height=args.height, output_dir=None
    )
    async with Client(build_server(settings)) as c:
        t0 = time.perf_counter()
        r = await c.call_tool("find_object", {"query": args.map_query, "max_steps": args.map_steps})
        st = (await c.call_tool("get_status", {})).structured_content or {}
        print(
            f"mapped with find_object({args.map_query!r}): {r.structured_content and r.structured_content['steps']} "
            f"steps in {time.perf_counter() - t0:.0f} s; {st.get('objects')} objects, "
            f"{st.get('mapped_area_m2')} m^2, {st.get('keyframes')} keyframes"
        )
        print(f"{'tool':<38} {'calls':>5} {'p50 ms':>8} {'p90 ms':>8}")
        for name, params in CALLS:
            times = []
            for _ in range(args.calls):
                t = time.perf_counter()
                r = await c.call_tool(name, params)
                times.append((time.perf_counter() - t) * 1e3)
                if r.is_error:
                    raise SystemExit(f"{name} failed: {r.content}")
            times.sort()
            label = name + (
                f"({', '.join(f'{k}={v!r}' for k, v in params.items())})" if params else ""
            )
            p90 = times[min(len(times) - 1, int(0.9 * len(times)))]
            print(f"{label:<38} {len(times):>5} {statistics.median(times):>8.1f} {p90:>8.1f}")


def main() -> None:
    warnings.filterwarnings("ignore", message=".*TBB threading layer.*")
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scene-seed", type=int, default=0)
    p.add_argument("--width", type=int, default=640)
    p.add_argument("--height", type=int, default=480)
    p.add_argument("--map-query", default="toilet")
    p.add_argument("--map-steps", type=int, default=300)
    p.add_argument("--calls", type=int, default=50)
    anyio.run(run, p.parse_args())


if __name__ == "__main__":
    main()
