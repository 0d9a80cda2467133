"""`ranger-mcp` / `ranger serve`: run the MCP server over stdio (default) or streamable HTTP."""

from __future__ import annotations

import logging
import sys
import warnings
from pathlib import Path
from typing import TYPE_CHECKING, Annotated, Literal

import typer

from server.settings import ServerSettings, Transport

if TYPE_CHECKING:
    from ranger.session import RobotSession

LogLevel = Literal["DEBUG", "INFO", "WARNING", "ERROR"]


def serve(
    transport: Annotated[
        Transport | None, typer.Option(help="stdio (default) or http (streamable HTTP).")
    ] = None,
    host: Annotated[
        str | None, typer.Option(help="HTTP bind address; non-loopback needs --token.")
    ] = None,
    port: Annotated[int | None, typer.Option(help="HTTP port.")] = None,
    token: Annotated[
        str | None,
        typer.Option(
            help="Bearer token HTTP clients must send; prefer RANGER_TOKEN (a flag shows in ps)."
        ),
    ] = None,
    scene_seed: Annotated[int | None, typer.Option(help="Generated apartment seed.")] = None,
    rooms: Annotated[int | None, typer.Option(help="Rooms of the generated apartment.")] = None,
    scene_file: Annotated[Path | None, typer.Option(help="Scene file instead of a seed.")] = None,
    start_seed: Annotated[int | None, typer.Option(help="Seed of the random start pose.")] = None,
    width: Annotated[int | None, typer.Option(help="Camera width, pixels.")] = None,
    height: Annotated[int | None, typer.Option(help="Camera height, pixels.")] = None,
    preset: Annotated[
        str | None,
        typer.Option(
            help="Navigation preset: privileged (default), rgb (camera only), paper, paper-rgb (models; a camera-only robot), ..."
        ),
    ] = None,
    robot_url: Annotated[
        str | None,
        typer.Option(
            help="A robot instead of the simulator: http://HOST:PORT (robot bridge) or ws://HOST:9090 (rosbridge)."
        ),
    ] = None,
    robot_mode: Annotated[
        str | None, typer.Option(help="Robot bridge: 'action' (its step API) or 'velocity'.")
    ] = None,
    robot_profile: Annotated[
        str | None, typer.Option(help="Robot action sizes and speeds: habitat or slow.")
    ] = None,
    detector_model: Annotated[
        str | None, typer.Option(help="Model presets: detector hub id or folder.")
    ] = None,
    segmenter_model: Annotated[
        str | None, typer.Option(help="Model presets: SAM-family hub id or folder.")
    ] = None,
    embedder_model: Annotated[
        str | None, typer.Option(help="Model presets: CLIP hub id or folder.")
    ] = None,
    models_offline: Annotated[
        bool | None,
        typer.Option(
            "--models-offline/--models-online", help="Model presets: no network, cache only."
        ),
    ] = None,
    device: Annotated[str | None, typer.Option(help="Model presets: auto, cpu or cuda.")] = None,
    max_steps: Annotated[int | None, typer.Option(help="Most actions per motion call.")] = None,
    max_motion_calls: Annotated[
        int | None, typer.Option(help="Most motion calls over the server's life.")
    ] = None,
    dry_run: Annotated[
        bool | None, typer.Option("--dry-run/--no-dry-run", help="Motion tools only plan.")
    ] = None,
    confirm_motion: Annotated[
        bool | None,
        typer.Option(
            "--confirm-motion/--no-confirm-motion",
            help="Motion tools return their plan and a token first; they move when called again with it.",
        ),
    ] = None,
    output_dir: Annotated[Path | None, typer.Option(help="Folder for server outputs.")] = None,
    video_dir: Annotated[
        list[Path] | None,
        typer.Option(help="Folder preview_video may read videos from (repeatable; default none)."),
    ] = None,
    max_video_s: Annotated[
        float | None, typer.Option(help="Longest video preview_video accepts, seconds.")
    ] = None,
    rerun: Annotated[
        str | None,
        typer.Option(help="Rerun recording: off (default), save:PATH.rrd, spawn, connect:ADDR."),
    ] = None,
    log_level: Annotated[LogLevel, typer.Option(help="Log level (logs go to stderr).")] = "INFO",
) -> None:
    """Serve the robot's tools over MCP. Every flag can also come from RANGER_<FLAG>."""
    # stdout belongs to the protocol on stdio: every log line goes to stderr
    logging.basicConfig(
        stream=sys.stderr, level=log_level, format="%(asctime)s %(name)s %(message)s"
    )
    warnings.filterwarnings("ignore", message=".*TBB threading layer.*")
    try:
        settings = ServerSettings.from_env(
            transport=transport,
            host=host,
            port=port,
            token=token,
            scene_seed=scene_seed,
            rooms=rooms,
            scene_file=scene_file,
            start_seed=start_seed,
            width=width,
            height=height,
            preset=preset,
            robot_url=robot_url,
            robot_mode=robot_mode,
            robot_profile=robot_profile,
            detector_model=detector_model,
            segmenter_model=segmenter_model,
            embedder_model=embedder_model,
            models_offline=models_offline,
            device=device,
            max_steps=max_steps,
            max_motion_calls=max_motion_calls,
            dry_run=dry_run,
            confirm_motion=confirm_motion,
            output_dir=output_dir,
            video_dirs=tuple(video_dir) if video_dir else None,
            max_video_s=max_video_s,
            rerun=rerun,
        )
        settings.nav_preset()
    except ValueError as err:
        typer.secho(f"error: {err}", err=True, fg=typer.colors.RED)
        raise typer.Exit(2) from None
    from ranger.envs.robot.http_env import RobotConnectionError
    from ranger.perception.models.loading import ModelNotAvailableError
    from server.app import build_session

    # the robot, the scene and the models before serving: a bad scene file, a sim preset on a
    # robot, missing weights or a robot that does not answer end here with one line and exit
    # code 2, not a traceback from inside the server's lifespan
    try:
        session = build_session(settings)
    except (ValueError, OSError, RobotConnectionError, ModelNotAvailableError) as err:
        typer.secho(f"error: {err}", err=True, fg=typer.colors.RED)
        raise typer.Exit(2) from None
    run(settings, session)


def run(settings: ServerSettings, session: RobotSession | None = None) -> None:
    """Run the server until the client goes away (stdio) or it is interrupted (HTTP);
    session: the robot session, built already (None: the server's start builds it)."""
    from server.app import build_server, build_session

    server = build_server(settings, build_session if session is None else lambda _: session)
    if settings.transport == Transport.STDIO:
        server.run("stdio")
        return
    import anyio
    import uvicorn

    from server.auth import BearerTokenMiddleware

    app = server.streamable_http_app(host=settings.host)
    asgi = BearerTokenMiddleware(app, settings.token) if settings.token else app
    logging.getLogger("ranger.server").info(
        "serving MCP on http://%s:%d/mcp%s",
        settings.host,
        settings.port,
        " (bearer token required)" if settings.token else "",
    )
    config = uvicorn.Config(asgi, host=settings.host, port=settings.port, log_level="warning")
    anyio.run(uvicorn.Server(config).serve)


def main() -> None:
    typer.run(serve)


if __name__ == "__main__":
    main()
