"""Attaching prior maps (contextual videos) to the live map.

A prior attaches when two independent verified placements agree on the same frame transform
T_live_prior: either two live frames located in the prior's place index (the robot
recognises where it is), or two of the prior's keyframes located in the live index (a new
video of a place already mapped). One placement is never enough: two agreeing ones make an
accidental match between similar-looking places very unlikely. Independent means from
different live views: two of the video's keyframes placed on the one live keyframe share its
features, and with them one wrong match (seen 0.75 m off with perfect geometry); two live
frames are two views even when both match the video's last keyframe. The transform merged is
the inlier-weighted mean of the placements that agree, not the last one. Until then the
prior stays pending and every tracked live frame is offered to it; a video of another place
simply never attaches.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ranger.context.place import PlaceIndex, frame_transform, planar_of, planar_transform
from ranger.context.prior import PriorMap, transforms_agree
from ranger.planning.fmm import Pose2D


@dataclass(frozen=True)
class AttachConfig:
    """agree_m / agree_rad: how close two placements' transforms must be; memory: earlier
    placements a new one is compared with; entries_tried: prior keyframes located in the
    live index when a video is added to an existing map; eager_frames / every_frames: each
    of the first eager_frames live frames is tried, then every every_frames-th (a try costs
    about as much as tracking a frame)."""

    eager_frames: int = 12
    every_frames: int = 3
    agree_m: float = 0.5
    agree_rad: float = math.radians(10.0)
    memory: int = 6
    entries_tried: int = 60


@dataclass(frozen=True)
class AttachReport:
    """Where a prior stands: attached or not, at which navigator step, the transform found
    (x m, y m, yaw rad of the video's frame in the live one), the inliers of the placement
    that completed it, and how many frames or keyframes were tried."""

    source: str
    attached: bool
    step: int | None
    transform: tuple[float, float, float] | None
    inliers: int
    tries: int


@dataclass(frozen=True)
class Candidate:
    """One verified placement: the transform it implies (4x4), the live view it came from
    (a live frame, or a keyframe of the live index) and its inliers."""

    T_live_prior: np.ndarray
    view: tuple[str, int]
    inliers: int


def consensus(candidates: list[Candidate]) -> np.ndarray:
    """The inlier-weighted mean of planar transforms (circular mean of the yaws)."""
    w = np.array([c.inliers for c in candidates], dtype=np.float64)
    xyz = np.array([planar_of(c.T_live_prior) for c in candidates])
    yaw = math.atan2(float(w @ np.sin(xyz[:, 2])), float(w @ np.cos(xyz[:, 2])))
    return planar_transform(float(w @ xyz[:, 0] / w.sum()), float(w @ xyz[:, 1] / w.sum()), yaw)


def agreed(
    earlier: list[Candidate], new: Candidate, meters: float, radians: float
) -> np.ndarray | None:
    """T_live_prior once new agrees (within meters and radians) with an earlier placement
    from another live view: the consensus of new and all earlier ones it agrees with; else
    None."""
    agree = [
        c for c in earlier if transforms_agree(c.T_live_prior, new.T_live_prior, meters, radians)
    ]
    if not any(c.view != new.view for c in agree):
        return None
    return consensus([*agree, new])


class _Pending:
    def __init__(self, prior: PriorMap) -> None:
        self.prior = prior
        self.candidates: list[Candidate] = []
        self.tries = 0
        self.frames = 0

    def offer(self, new: Candidate, memory: int, m: float, rad: float) -> np.ndarray | None:
        T = agreed(self.candidates, new, m, rad)
        self.candidates = [*self.candidates, new][-memory:]
        return T


class PriorAttacher:
    """Pending priors and the attachment reports of one live map."""

    def __init__(self, config: AttachConfig | None = None) -> None:
        self.config = config or AttachConfig()
        self._pending: list[_Pending] = []
        self._reports: dict[int, AttachReport] = {}  # attached priors only
        self._order: list[PriorMap] = []

    @property
    def pending(self) -> bool:
        return bool(self._pending)

    def add(self, prior: PriorMap) -> None:
        self._pending.append(_Pending(prior))
        self._order.append(prior)

    def report(self, prior: PriorMap) -> AttachReport:
        for p in self._pending:
            if p.prior is prior:
                return AttachReport(prior.source, False, None, None, 0, p.tries)
        return self._reports[id(prior)]

    def reports(self) -> tuple[AttachReport, ...]:
        """One report per prior, in the order they were added."""
        return tuple(self.report(p) for p in self._order)

    def _done(
        self, p: _Pending, T: np.ndarray, step: int, inliers: int
    ) -> tuple[PriorMap, np.ndarray]:
        self._pending.remove(p)
        self._reports[id(p.prior)] = AttachReport(
            p.prior.source, True, step, planar_of(T), inliers, p.tries
        )
        return p.prior, T

    def offer_frame(
        self,
        rgb: np.ndarray,
        T_live_cam: np.ndarray,
        camera_height_m: float,
        pitch_rad: float,
        step: int,
    ) -> list[tuple[PriorMap, np.ndarray]]:
        """Locate a live frame in each pending prior; the priors that now attach, each with
        T_live_prior."""
        c = self.config
        out = []
        for p in list(self._pending):
            p.frames += 1
            if p.frames > c.eager_frames and p.frames % max(1, c.every_frames):
                continue
            p.tries += 1
            if rgb.shape[:2] != (p.prior.index.intrinsics.height, p.prior.index.intrinsics.width):
                continue  # a video at another resolution: only keyframe-to-keyframe applies
            pl = p.prior.index.locate(rgb, camera_height_m, pitch_rad)
            if pl is None:
                continue
            cand = Candidate(
                frame_transform(T_live_cam, pl.T_index_cam), ("frame", p.frames), pl.inliers
            )
            T = p.offer(cand, c.memory, c.agree_m, c.agree_rad)
            if T is not None:
                out.append(self._done(p, T, step, pl.inliers))
        return out

    def offer_index(self, live: PlaceIndex, step: int) -> list[tuple[PriorMap, np.ndarray]]:
        """Locate each pending prior's keyframes in the live index; the priors that attach."""
        c = self.config
        out: list[tuple[PriorMap, np.ndarray]] = []
        if not len(live):
            return out
        for p in list(self._pending):
            entries = p.prior.index.entries
            if not entries:
                continue
            n = min(len(entries), c.entries_tried)
            for k in np.unique(np.linspace(0, len(entries) - 1, n).astype(int)):
                e = entries[int(k)]
                p.tries += 1
                pl = live.locate_entry(e, Pose2D.from_T_world_cam(e.T_world_cam).pitch_rad)
                if pl is None:
                    continue
                cand = Candidate(
                    frame_transform(pl.T_index_cam, e.T_world_cam),
                    ("live keyframe", pl.entry),
                    pl.inliers,
                )
                T = p.offer(cand, c.memory, c.agree_m, c.agree_rad)
                if T is not None:
                    out.append(self._done(p, T, step, pl.inliers))
                    break
        return out
