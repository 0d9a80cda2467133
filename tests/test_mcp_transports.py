"""The real server as a subprocess: over stdio, over streamable HTTP with a bearer token, and
driven by the MCP Inspector CLI."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path

import httpx
import httpx2
import pytest
from mcp import Client, StdioServerParameters
from mcp.client.streamable_http import streamable_http_client
from rerun.chunk import RrdReader

ROOT = Path(__file__).resolve().parents[1]
HTTP_ARGS = ["--transport", "http", "--port"]
SMALL = ["--scene-seed", "1", "--rooms", "4", "--width", "160", "--height", "120"]


@pytest.fixture
def anyio_backend() -> str:
    return "asyncio"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@pytest.mark.anyio
async def test_stdio_subprocess(tmp_path: Path) -> None:
    rrd = tmp_path / "server.rrd"
    args = ["-m", "server", *SMALL, "--max-steps", "30", "--output-dir", str(tmp_path)]
    args += ["--rerun", f"save:{rrd}"]
    params = StdioServerParameters(command=sys.executable, args=args, cwd=ROOT)
    async with Client(params) as c:
        names = {t.name for t in (await c.list_tools()).tools}
        assert {"find_object", "list_objects", "get_value_map", "stop"} <= names
        r = await c.call_tool("find_object", {"query": "sofa", "max_steps": 12})
        assert not r.is_error and r.structured_content is not None
        steps = r.structured_content["steps"]
        assert 1 <= steps <= 12
        r = await c.call_tool("list_objects", {})
        assert not r.is_error
        r = await c.call_tool("find_object", {"query": "sofa", "max_steps": 31})
        assert r.is_error and "limit of 30" in " ".join(getattr(b, "text", "") for b in r.content)
    assert len(list(tmp_path.glob("find_object_*.png"))) == 1
    # the server's recording holds every step of the call
    status = [c for c in RrdReader(rrd).stream() if c.entity_path == "/status"]
    assert sum(c.num_rows for c in status) == steps


@pytest.fixture
def http_server(tmp_path: Path) -> Iterator[tuple[str, str]]:
    port = _free_port()
    token = "test-token-123"
    tmp = str(tmp_path)
    proc = subprocess.Popen(
        [sys.executable, "-m", "server", *SMALL, *HTTP_ARGS, str(port), "--output-dir", tmp],
        cwd=ROOT,
        env={**os.environ, "RANGER_TOKEN": token},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    url = f"http://127.0.0.1:{port}/mcp"
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            try:
                httpx.get(url, timeout=1.0)
                break
            except httpx.TransportError:
                time.sleep(0.3)
        yield url, token
    finally:
        proc.terminate()
        proc.wait(30)


@pytest.mark.anyio
async def test_streamable_http_with_bearer_token(http_server: tuple[str, str]) -> None:
    url, token = http_server
    r = httpx.post(url, json={"jsonrpc": "2.0", "id": 1, "method": "ping"}, timeout=10)
    assert r.status_code == 401 and "bearer token" in r.text
    r = httpx.post(
        url,
        json={"jsonrpc": "2.0", "id": 1, "method": "ping"},
        headers={"Authorization": "Bearer wrong"},
        timeout=10,
    )
    assert r.status_code == 401
    http = httpx2.AsyncClient(
        headers={"Authorization": f"Bearer {token}"}, timeout=httpx2.Timeout(30, read=300)
    )
    async with http, Client(streamable_http_client(url, http_client=http)) as c:
        r = await c.call_tool("get_status", {})
        assert not r.is_error and r.structured_content is not None
        assert r.structured_content["running"] is None
        r = await c.call_tool("find_object", {"query": "bed", "max_steps": 10})
        assert not r.is_error and r.structured_content["steps"] <= 10  # type: ignore[index]


def test_http_refuses_a_public_bind_without_token() -> None:
    p = subprocess.run(
        [sys.executable, "-m", "server", "--transport", "http", "--host", "0.0.0.0"],
        cwd=ROOT,
        env={k: v for k, v in os.environ.items() if k != "RANGER_TOKEN"},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert p.returncode == 2 and "set a bearer token" in p.stderr


def test_a_bad_scene_or_robot_fails_at_start_with_one_line(tmp_path: Path) -> None:
    """Regression: a missing scene file, an out-of-range room count or a robot that does not
    answer failed inside the server's lifespan, with a full traceback on stderr; they now
    end the start with 'error: ...' and exit code 2."""
    cases = [
        (["--scene-file", str(tmp_path / "none.json")], "file does not exist"),
        (["--rooms", "99"], "num_rooms must be in 3..8"),
        (["--robot-url", "http://127.0.0.1:9", "--preset", "paper"], "did not answer"),
    ]
    for args, message in cases:
        p = subprocess.run(
            [sys.executable, "-m", "server", *args],
            cwd=ROOT,
            stdin=subprocess.DEVNULL,
            capture_output=True,
            text=True,
            timeout=180,
        )
        assert p.returncode == 2, (args, p.stderr[-2000:])
        assert "error: " in p.stderr and message in p.stderr, (args, p.stderr[-2000:])
        assert "Traceback" not in p.stderr and "│" not in p.stderr, args  # no rich box


def _inspector() -> list[str]:
    """The MCP Inspector CLI and a Node >= 22.19 that scripts/setup.sh installs in .node/."""
    node_dir = ROOT / ".node" / "node_modules"
    node = node_dir / "node" / "bin" / "node"
    cli = node_dir / "@modelcontextprotocol" / "inspector" / "clients" / "launcher" / "build"
    cli = cli / "index.js"
    if not (node.exists() and cli.exists()):
        pytest.fail(f"MCP Inspector not installed under {node_dir}; run bash scripts/setup.sh")
    return [str(node), str(cli)]


#: the server imports torch, transformers and open3d before it answers: on a loaded
#: 2-core machine that took longer than the Inspector's default 15 s connect timeout
WAIT = ["--connect-timeout", "120000"]


def test_inspector_cli_lists_tools_and_calls_list_objects() -> None:
    cmd = _inspector()
    server = [sys.executable, "-m", "server", *SMALL]
    env = {**os.environ, "PATH": f"{Path(cmd[0]).parent}:{os.environ['PATH']}"}
    listed = subprocess.run(
        [*cmd, "--cli", *server, *WAIT, "--method", "tools/list"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert listed.returncode == 0, listed.stderr[-2000:]
    names = {t["name"] for t in json.loads(listed.stdout)["tools"]}
    assert {"find_object", "navigate_to", "list_objects", "get_value_map"} <= names
    called = subprocess.run(
        [*cmd, "--cli", *server, *WAIT, "--method", "tools/call", "--tool-name", "list_objects"],
        cwd=ROOT,
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    assert called.returncode == 0, called.stderr[-2000:]
    out = json.loads(called.stdout)
    assert out.get("isError") in (None, False)
    assert out["structuredContent"]["total_mapped"] == 0
