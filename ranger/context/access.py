"""What a server lets callers preview: allowed folders, the video caps, and the parts a
video needs on a given robot (the simulator's stand-ins for perception need the tour's
recorded poses; real models work on any frame)."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Protocol

from ranger.context.video import VideoConfig, VideoError, VideoStream
from ranger.envs.base import Frame
from ranger.geometry.base import GeometryBackend
from ranger.perception.base import Perception


@dataclass(frozen=True)
class VideoAccess:
    """allowed_dirs: the only folders videos are read from (after resolving links; none:
    previews are refused); video: the frame / duration caps and sub-sampling."""

    allowed_dirs: tuple[Path, ...] = ()
    video: VideoConfig = field(default_factory=VideoConfig)

    def resolve(self, path: str) -> Path:
        """The real path of a requested video, or VideoError when it is outside the allowed
        folders (checked before anything is opened, so nothing else is read)."""
        if not self.allowed_dirs:
            raise VideoError(
                "this server reads no videos: start it with --video-dir FOLDER to allow one"
            )
        if not path.strip() or "\x00" in path:
            raise VideoError("the video path is empty or malformed")
        try:
            p = Path(path).expanduser()
            if not p.is_absolute():
                p = self.allowed_dirs[0] / p
            real = p.resolve()
        except (RuntimeError, OSError) as err:  # ~unknownuser, a symlink loop, no permission
            raise VideoError(f"{path}: the path cannot be resolved ({err})") from None
        for d in self.allowed_dirs:
            if real.is_relative_to(d.resolve()):
                return real
        allowed = ", ".join(str(d) for d in self.allowed_dirs)
        raise VideoError(
            f"{path}: outside the folders this server may read videos from ({allowed})"
        )


@dataclass(frozen=True)
class VideoInputs:
    """The video's frames as the perception must see them (None: the stream itself), and
    the perception and geometry for the video (None: the navigator's own / a fresh one of
    its kind)."""

    frames: Iterable[Frame] | None = None
    perception: Perception | None = None
    geometry: GeometryBackend | None = None


class VideoAdapter(Protocol):
    """Supplies what a video needs on this robot; raises ValueError when it cannot."""

    def inputs(self, stream: VideoStream) -> VideoInputs: ...
