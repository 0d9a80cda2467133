"""A place index: keyframes with ORB features and metric 3D points, for relocalisation.

A frame is located in the index by image retrieval (its features vote for the entries that
hold their nearest descriptors) followed by geometric verification against the retrieved
keyframe: a RANSAC PnP pose on the matches with a 3D point, or, when too few have one, the
essential matrix of all matches (rotation and direction of travel) with the few 3D points
fixing the length. Either is accepted only when enough matches are inliers
(> attach_inlier_ratio), the camera it implies stands at the expected height, level as
expected (a wrong match gives a camera in the floor or tilted), and a planar refinement
on all matches agrees. Works with any geometry: the points come from whatever point map the
keyframe had, or, for a view without one (a turn in place), from the map (with_points)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import cv2
import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.geometry.base import PointMap
from ranger.geometry.rgb.features import (
    FeatureConfig,
    Features,
    OrbExtractor,
    bit_distances,
    descriptor_bits,
    match_global,
)
from ranger.geometry.rgb.keyframes import global_descriptor
from ranger.geometry.rgb.planar import PlanarPose, wrap
from ranger.geometry.rgb.pose import MatchSet, PoseSolverConfig, fit_planar_pose
from ranger.planning.fmm import Pose2D


@dataclass(frozen=True)
class PlaceIndexConfig:
    """tracking_width_px: feature resolution; candidates: keyframes verified per query;
    vote_features: features per keyframe (and twice as many of the query's) that vote in
    retrieval;
    min_inliers / attach_inlier_ratio: verification thresholds; reprojection_px: PnP
    inlier threshold (tracking pixels); min_epipolar_matches / epipolar_px: matches a frame
    needs, and the RANSAC threshold (tracking pixels), to be placed by the essential matrix
    when too few matches have a 3D point for PnP; baseline_starts_m: where along its
    direction of travel the refinement starts (the 3D points fix the length);
    min_scale_points: 3D points that must agree with the refined pose; height_tolerance
    (a fraction: the map's scale may be off by as much) / tilt_tolerance_rad: how far the
    placed camera may be from the expected height and pitch, and from zero roll;
    min_confidence: point-map confidence a keyframe point needs to be indexed (below the
    maps' threshold: RANSAC and the checks reject wrong depths, and more points attach
    more often);
    features: ORB with the full scale pyramid and 31 px patches (views a meter apart along
    the view direction differ in scale; with the tracker's short pyramid and small patches
    fewer of their matches are correct);
    video_spacing_m / video_spacing_rad: a previewed video's frames between keyframes are
    indexed too when no entry is this close in position or heading (keyframes follow
    tracking, which holds over long straight walks; a robot must recognise any stretch of
    the video, and views more than about a meter apart rarely match);
    zbuffer_cell_px / zbuffer_range_m: a view tracked without a point map of its own (a
    turn in place has no baseline for depth) takes its features' depths from the map's
    points within this range, the nearest in each cell of this size (tracking pixels)."""

    tracking_width_px: int = 640
    candidates: int = 4
    vote_features: int = 250
    min_inliers: int = 15
    attach_inlier_ratio: float = 0.3
    reprojection_px: float = 5.0
    height_tolerance: float = 0.35
    tilt_tolerance_rad: float = math.radians(8.0)
    min_confidence: float = 1.5
    min_scale_points: int = 5
    min_epipolar_matches: int = 30
    epipolar_px: float = 1.0
    baseline_starts_m: tuple[float, ...] = (0.3, 0.7, 1.5, 3.0)
    features: FeatureConfig = field(
        default_factory=lambda: FeatureConfig(max_features=2000, levels=8, patch_px=31)
    )
    video_spacing_m: float = 0.5
    video_spacing_rad: float = math.radians(20.0)
    zbuffer_cell_px: int = 8
    zbuffer_range_m: float = 8.0
    solver: PoseSolverConfig = field(default_factory=PoseSolverConfig)


@dataclass(frozen=True, eq=False)
class PlaceEntry:
    """One indexed keyframe: retrieval descriptor, features (tracking pixels) and their world
    points (meters, NaN where the depth was not trusted), camera pose and height."""

    descriptor: np.ndarray
    features: Features
    points_world: np.ndarray
    T_world_cam: np.ndarray
    camera_height_m: float

    def moved(self, T_new_old: np.ndarray) -> PlaceEntry:
        """The same keyframe with its pose and points in another frame (T_new_old)."""
        p = self.points_world @ T_new_old[:3, :3].T + T_new_old[:3, 3]
        return PlaceEntry(
            self.descriptor, self.features, p, T_new_old @ self.T_world_cam, self.camera_height_m
        )


@dataclass(frozen=True, eq=False)
class _Solution:
    """A verifier's pose before refinement: starting poses (T_world_cam), the matches it
    rests on, how far (m) refinement may move it, the keyframe's centre and, for the
    essential matrix, the direction of travel from it (world, unit; its length unknown)."""

    T_world_cam: list[np.ndarray]
    support: np.ndarray
    reach_m: float
    origin: np.ndarray
    direction: np.ndarray | None

    def agrees(self, p: PlanarPose, camera_height_m: float, height_tolerance_m: float) -> bool:
        """Whether the refined pose stays with the solution: within reach_m and 8 degrees of
        the first start, or, for a direction of travel, on it (15 degrees) at a baseline
        that keeps the camera's height within height_tolerance_m."""
        q = Pose2D.from_T_world_cam(self.T_world_cam[0])
        if abs(wrap(p.yaw_rad - q.yaw_rad)) > math.radians(8):
            return False
        if self.direction is None:
            return math.hypot(p.x_m - q.x_m, p.y_m - q.y_m) <= self.reach_m and (
                abs(self.T_world_cam[0][2, 3] - camera_height_m) <= height_tolerance_m
            )
        d = np.array([p.x_m - self.origin[0], p.y_m - self.origin[1]])
        b = float(np.linalg.norm(d))
        if b < 1e-6:
            return False
        flat = float(np.linalg.norm(self.direction[:2]))
        cos = float(d @ self.direction[:2]) / (b * max(flat, 1e-9))
        climb = b * abs(float(self.direction[2])) / max(flat, 1e-9)
        return cos > math.cos(math.radians(15)) and climb <= height_tolerance_m


@dataclass(frozen=True)
class Placement:
    """Where a frame is in the index: T_index_cam (4x4, meters), the planar pose, the
    number of verified inliers and the matched entry's position in the index."""

    T_index_cam: np.ndarray
    pose: PlanarPose
    inliers: int
    entry: int


def planar_transform(x_m: float, y_m: float, yaw_rad: float) -> np.ndarray:
    """4x4 rotation about world z by yaw_rad, then translation (x_m, y_m, 0)."""
    c, s = math.cos(yaw_rad), math.sin(yaw_rad)
    T = np.eye(4)
    T[:2, :2] = [[c, -s], [s, c]]
    T[:2, 3] = (x_m, y_m)
    return T


def planar_of(T: np.ndarray) -> tuple[float, float, float]:
    """(x_m, y_m, yaw_rad) of the planar part of a 4x4 frame-to-frame transform."""
    return float(T[0, 3]), float(T[1, 3]), math.atan2(float(T[1, 0]), float(T[0, 0]))


def frame_transform(T_a_cam: np.ndarray, T_b_cam: np.ndarray) -> np.ndarray:
    """T_a_b, planar (rotation about z, translation in x and y), from one camera's pose in
    two frames: both frames have z up and the floor at z = 0."""
    T = T_a_cam @ np.linalg.inv(T_b_cam)
    return planar_transform(*planar_of(T))


class PlaceIndex:
    """Keyframes of one map frame, searchable by image (see the module docstring)."""

    def __init__(
        self, intrinsics: CameraIntrinsics, config: PlaceIndexConfig | None = None
    ) -> None:
        self.config = config or PlaceIndexConfig()
        self._intr = intrinsics
        tw = min(self.config.tracking_width_px, intrinsics.width)
        # the camera at tracking resolution
        self._track = intrinsics.scaled(tw, round(intrinsics.height * tw / intrinsics.width))
        self._K = self._track.K
        self._orb = OrbExtractor(self.config.features)
        self.entries: list[PlaceEntry] = []
        self._bank: tuple[int, np.ndarray, np.ndarray] | None = None

    def __len__(self) -> int:
        return len(self.entries)

    @property
    def intrinsics(self) -> CameraIntrinsics:
        return self._intr

    def _gray(self, rgb: np.ndarray) -> np.ndarray:
        if (rgb.shape[1], rgb.shape[0]) != (self._intr.width, self._intr.height):
            raise ValueError(
                f"image is {rgb.shape[1]}x{rgb.shape[0]}, the index's camera is {self._intr.width}x{self._intr.height}"
            )
        g = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
        size = (self._track.width, self._track.height)
        return cv2.resize(g, size, interpolation=cv2.INTER_AREA)

    def entry(
        self, rgb: np.ndarray, T_world_cam: np.ndarray, point_map: PointMap, camera_height_m: float
    ) -> PlaceEntry:
        """An entry from a frame, its pose and its point map (points of min_confidence)."""
        g = self._gray(rgb)
        feats = self._orb(g)
        h, w = point_map.confidence.shape
        scale = self._intr.width / self._track.width
        cols = np.clip((feats.uv[:, 0] * scale / point_map.stride).astype(int), 0, w - 1)
        rows = np.clip((feats.uv[:, 1] * scale / point_map.stride).astype(int), 0, h - 1)
        pc = point_map.points_cam[rows, cols].astype(np.float64)
        ok = (point_map.confidence[rows, cols] >= self.config.min_confidence) & (pc[:, 2] > 0.1)
        pw = pc @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
        pw[~ok] = np.nan
        return PlaceEntry(global_descriptor(g), feats, pw, T_world_cam.copy(), camera_height_m)

    def view(self, rgb: np.ndarray, T_world_cam: np.ndarray, camera_height_m: float) -> PlaceEntry:
        """An entry from a frame without depth (every point NaN): see with_points."""
        g = self._gray(rgb)
        feats = self._orb(g)
        nan = np.full((len(feats), 3), np.nan)
        return PlaceEntry(global_descriptor(g), feats, nan, T_world_cam.copy(), camera_height_m)

    def with_points(self, entry: PlaceEntry, points_world: np.ndarray) -> PlaceEntry:
        """The entry with each feature's point where its ray meets the map: world points
        (N, 3, meters) projected into the entry's camera, the nearest of each z-buffer cell
        (zbuffer_cell_px) that at least two points fall in; NaN where none do. The nearest:
        a surface in front hides what is behind it, and two: one stray point is no
        surface."""
        c = self.config
        T = entry.T_world_cam
        pc = (np.asarray(points_world, np.float64) - T[:3, 3]) @ T[:3, :3]
        pc = pc[self._track.in_image(pc, 0.1) & (pc[:, 2] < c.zbuffer_range_m)]
        K = self._K
        w, h = self._track.width, self._track.height
        cell = c.zbuffer_cell_px
        gw, gh = -(-w // cell), -(-h // cell)
        puv = self._track.project(pc)
        flat = (puv[:, 1] // cell).astype(int) * gw + (puv[:, 0] // cell).astype(int)
        depth = np.full(gw * gh, np.inf)
        np.minimum.at(depth, flat, pc[:, 2])
        depth[np.bincount(flat, minlength=gw * gh) < 2] = np.inf
        uv = entry.features.uv.astype(np.float64)
        fu = np.clip((uv[:, 0] // cell).astype(int), 0, gw - 1)
        fv = np.clip((uv[:, 1] // cell).astype(int), 0, gh - 1)
        d = depth[fv * gw + fu]
        d[~np.isfinite(d)] = np.nan
        rays = np.c_[
            (uv[:, 0] - K[0, 2]) / K[0, 0], (uv[:, 1] - K[1, 2]) / K[1, 1], np.ones(len(uv))
        ]
        p = (rays * d[:, None]) @ T[:3, :3].T + T[:3, 3]
        return PlaceEntry(entry.descriptor, entry.features, p, T.copy(), entry.camera_height_m)

    def covers(self, T_world_cam: np.ndarray, meters: float, radians: float) -> bool:
        """Whether an entry's camera is within meters and radians (heading) of this pose."""
        p = Pose2D.from_T_world_cam(T_world_cam)
        for e in self.entries:
            q = Pose2D.from_T_world_cam(e.T_world_cam)
            if (
                math.hypot(q.x_m - p.x_m, q.y_m - p.y_m) < meters
                and abs(wrap(q.yaw_rad - p.yaw_rad)) < radians
            ):
                return True
        return False

    def add(self, entry: PlaceEntry) -> None:
        self.entries.append(entry)

    def locate(self, rgb: np.ndarray, camera_height_m: float, pitch_rad: float) -> Placement | None:
        """The verified pose of an image in this index's frame, or None."""
        return self.locate_features(self._gray(rgb), camera_height_m, pitch_rad)

    def locate_entry(self, entry: PlaceEntry, pitch_rad: float) -> Placement | None:
        """Where another index's keyframe is in this one."""
        return self._verify_all(entry.descriptor, entry.features, entry.camera_height_m, pitch_rad)

    def locate_features(
        self, gray: np.ndarray, camera_height_m: float, pitch_rad: float
    ) -> Placement | None:
        return self._verify_all(
            global_descriptor(gray), self._orb(gray), camera_height_m, pitch_rad
        )

    def _verify_all(
        self, desc: np.ndarray, feats: Features, camera_height_m: float, pitch_rad: float
    ) -> Placement | None:
        c = self.config
        if not self.entries or len(feats) < c.min_inliers:
            return None
        for k in self._retrieve(desc, feats):
            p = self._verify(int(k), feats, camera_height_m, pitch_rad)
            if p is not None:
                return p
        return None

    def _vote_bank(self) -> tuple[np.ndarray, np.ndarray]:
        """Stacked 0/1 bits (float32) of the indexed features (at most vote_features per
        entry; with or without a 3D point, as the essential matrix places a frame by
        both), and the entry each row belongs to; rebuilt when entries were added."""
        if self._bank is None or self._bank[0] != len(self.entries):
            rows, owner = [], []
            n = self.config.vote_features
            for k, e in enumerate(self.entries):
                d = e.features.desc[:n]
                rows.append(descriptor_bits(d))
                owner.append(np.full(len(d), k))
            bits = np.vstack(rows) if rows else np.zeros((0, 256), np.float32)
            self._bank = (
                len(self.entries),
                bits,
                np.concatenate(owner) if owner else np.zeros(0, int),
            )
        return self._bank[1], self._bank[2]

    def _retrieve(self, desc: np.ndarray, feats: Features) -> list[int]:
        """Entries to verify, best first: votes of the query's features for the entry that
        holds their nearest indexed descriptor (within max_hamming), ties broken by the
        tiny-image similarity. A tiny image alone ranks the right keyframe poorly once the
        viewpoint moved by a meter; descriptor votes do not care where features are."""
        c = self.config
        bits, owner = self._vote_bank()
        tiny = np.array([float(e.descriptor @ desc) for e in self.entries])
        if len(bits) == 0:
            return [int(k) for k in np.argsort(-tiny)[: c.candidates]]
        d = bit_distances(descriptor_bits(feats.desc[: c.vote_features * 2]), bits)
        j = d.argmin(axis=1)
        good = d[np.arange(len(d)), j] <= c.features.max_hamming * 0.75
        votes = np.bincount(owner[j[good]], minlength=len(self.entries)).astype(np.float64)
        order = np.lexsort((-tiny, -votes))
        return [int(k) for k in order[: c.candidates] if votes[k] > 0]

    def _verify(
        self, k: int, feats: Features, camera_height_m: float, pitch_rad: float
    ) -> Placement | None:
        """Verify entry k against a frame's features: PnP on the matches with a 3D point,
        else the essential matrix of all matches (a view with depth for only a few of its
        features, such as one of a turn in place). Either is refined on all matches, the
        essential matrix from several baseline lengths (the 3D points pick one), and must
        keep most of its inliers and agree with at least min_scale_points 3D points."""
        c = self.config
        e = self.entries[k]
        i, j = match_global(e.features, feats, c.features.max_hamming, c.features.ratio)
        known = np.isfinite(e.points_world[i, 0])
        T_kf = e.T_world_cam
        pw = e.points_world[i].astype(np.float64)
        pc = (pw - T_kf[:3, 3]) @ T_kf[:3, :3]
        uv_kf = e.features.uv[i].astype(np.float64)
        uv = feats.uv[j].astype(np.float64)
        depth = np.where(known, pc[:, 2], np.nan)
        matches = MatchSet(T_kf, uv_kf, depth, uv, self._K, np.zeros(len(i), dtype=bool))
        for solution in (self._pnp(pw, known, uv, T_kf), self._epipolar(known, uv_kf, uv, T_kf)):
            if solution is None:
                continue
            T0 = solution.T_world_cam[0]
            if (
                abs(Pose2D.from_T_world_cam(T0).pitch_rad - pitch_rad) > c.tilt_tolerance_rad
                or abs(float(T0[2, 0])) > math.sin(c.tilt_tolerance_rad)  # roll
            ):
                continue  # tilted: the matches agree by accident
            starts = [Pose2D.from_T_world_cam(T) for T in solution.T_world_cam]
            guesses = [PlanarPose(q.x_m, q.y_m, q.yaw_rad, pitch_rad) for q in starts]
            fit = fit_planar_pose(
                matches,
                camera_height_m,
                pitch_rad,
                guesses[0],
                np.array([solution.reach_m, solution.reach_m, 0.2]),
                guesses,
                c.solver,
            )
            # the refined pose keeps most of what the solver found, and the 3D points agree
            kept = int(fit.inliers[solution.support].sum())
            if kept < max(c.min_inliers, 0.7 * solution.support.sum()) or (
                int(fit.inliers[known].sum()) < c.min_scale_points
            ):
                continue
            p = fit.pose
            if not solution.agrees(p, camera_height_m, c.height_tolerance * camera_height_m):
                continue
            return Placement(p.T_world_cam(camera_height_m), p, fit.inlier_count, k)
        return None

    def _pnp(
        self, pw: np.ndarray, known: np.ndarray, uv: np.ndarray, T_kf: np.ndarray
    ) -> _Solution | None:
        """RANSAC PnP on the matches with a 3D point (world points pw)."""
        c = self.config
        n = int(known.sum())
        if n < c.min_inliers:
            return None
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            pw[known],
            uv[known],
            self._K,
            None,
            iterationsCount=200,
            reprojectionError=c.reprojection_px,
            confidence=0.995,
            flags=cv2.SOLVEPNP_EPNP,
        )
        if not ok or inl is None or len(inl) < max(c.min_inliers, c.attach_inlier_ratio * n):
            return None
        R_cam_world, _ = cv2.Rodrigues(rvec)
        T_world_cam = np.eye(4)
        T_world_cam[:3, :3] = R_cam_world.T
        T_world_cam[:3, 3] = (-R_cam_world.T @ tvec).ravel()
        support = np.zeros(len(uv), dtype=bool)
        support[np.flatnonzero(known)[np.asarray(inl, dtype=int).ravel()]] = True
        return _Solution([T_world_cam], support, 0.3, T_kf[:3, 3], None)

    def _epipolar(
        self, known: np.ndarray, uv_kf: np.ndarray, uv: np.ndarray, T_kf: np.ndarray
    ) -> _Solution | None:
        """The essential matrix of all matches (RANSAC): the rotation and the direction of
        travel from the keyframe, with starts at baseline_starts_m along it."""
        c = self.config
        if len(uv) < c.min_epipolar_matches or known.sum() < c.min_scale_points:
            return None
        E, mask = cv2.findEssentialMat(
            uv_kf, uv, self._K, method=cv2.RANSAC, prob=0.999, threshold=c.epipolar_px
        )
        if E is None or E.shape != (3, 3) or mask is None:
            return None  # none, or several solutions stacked: too few constraints
        inl, R, t, _ = cv2.recoverPose(E, uv_kf, uv, self._K, mask=mask.copy())
        if inl < max(c.min_inliers, c.attach_inlier_ratio * len(uv)):
            return None
        # cam = R kf + t: the camera's centre is at -R^T t in the keyframe's coordinates
        direction = T_kf[:3, :3] @ (-R.T @ t.ravel())
        starts = []
        for b in c.baseline_starts_m:
            T = np.eye(4)
            T[:3, :3] = T_kf[:3, :3] @ R.T
            T[:3, 3] = T_kf[:3, 3] + b * direction
            starts.append(T)
        return _Solution(starts, mask.ravel() > 0, 10.0, T_kf[:3, 3], direction)
