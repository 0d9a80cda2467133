"""Semantic object map: association and fusion of detections into 3D objects.

A detection j is compared with each mapped object i by
    s(i, j) = w_vis * S_vis + w_geo * S_geo
with S_vis the cosine similarity of their features and S_geo the geometric overlap of their
point clouds (voxel overlap, see `geometric_overlap`). Below tau, or with S_vis below
min_visual whatever the overlap, the detection founds a new object; otherwise it is merged
into the best match: points are concatenated and voxel down-sampled, the feature becomes
the mean weighted by detection count, the confidence is the max over observations and the
label the most frequent one.

Observations placed by their floor contact (mapping/ground_contact.py, no depth) are
stand-ins: they associate within a tolerance that grows with their range, a depth-backed
view of the object replaces their points, a nearer stand-in replaces a farther one, and
they never move a depth-backed object's points.
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from ranger.camera import CameraIntrinsics
from ranger.geometry.base import CONFIDENCE_THRESHOLD, PointMap
from ranger.perception.base import Detection, normalize


@dataclass(frozen=True)
class ObjectMapConfig:
    """Defaults: equal weights, tau 0.55 (same label + any overlap merges; same label far
    apart does not), 5 cm storage voxels, 10 cm overlap voxels; contact_tolerance: a
    ground-contact stand-in overlaps within this fraction of its range; min_visual:
    features less alike than this never associate, however much the points overlap. Two
    objects side by side (a toilet against a bathtub, a nightstand against a bed) have
    touching clouds, so the overlap term alone cleared tau and the merged feature stopped
    matching either. 0.75 suits the MiniLM space of the simulator perception: over 486
    merges in four rgb episodes, views of one label were >= 0.84 in 99% of them, and
    neighbouring labels are 0.49-0.67 apart (bed / nightstand 0.60); a detector's wrong
    label does not matter, since the feature comes from the pixels. Another embedder needs
    its own value. max_vouched_run: in-view frames since a detection was last fused into
    an object that a box of its label may vouch for it (objects_under_boxes); after that
    such frames count as misses (None: no limit). Seed-100-0-004: monocular depth put
    one sofa view 3 m in front of the sofa; the real sofa's boxes, behind it, vouched for
    it ten frames in a row as the robot walked up to it, and it stopped there.
    provisional_beyond_m: a depth view farther than this (horizontal meters) stands in
    until a nearer view, as a ground-contact stand-in does, instead of adding its points
    for good (None: every depth view adds up). Monocular depth's error grows with the
    square of the range, and window matching bleeds an object into what stands in front
    of it: in seed-103-0-003 a sofa's first view, from 4.6 m, put 48 points on the coffee
    table in front of it; every nearer view kept them, and the robot stopped at the table."""

    w_vis: float = 0.5
    w_geo: float = 0.5
    tau: float = 0.55
    voxel_m: float = 0.05
    overlap_voxel_m: float = 0.1
    min_points: int = 8
    max_points: int = 4000
    contact_tolerance: float = 0.1
    min_visual: float = 0.75
    max_vouched_run: int | None = 4
    provisional_beyond_m: float | None = None


@dataclass(frozen=True, eq=False)
class ObjectObservation:
    """One detection lifted to 3D: world points (meters), feature, label and score;
    contact_range_m: set when the points are a ground-contact stand-in placed at this
    horizontal range (meters), None when they come from depth; foot_xy_m: where the
    detection's floor contact was seen (world x, y in meters), whatever placed it; None
    where the floor is not seen just below the mask (the lowest pixel of a monitor on a
    stand is no contact). view_range_m: for depth points, the horizontal range (meters)
    from the camera to their median."""

    label: str
    score: float
    points_world: np.ndarray
    feature: np.ndarray
    contact_range_m: float | None = None
    foot_xy_m: tuple[float, float] | None = None
    view_range_m: float | None = None


@dataclass(eq=False)
class MappedObject:
    """A fused object. Counters: detections merged into it, times it was in view, and times it
    was in view but not detected (used to reject false positives), and the in-view frames
    since a detection was last fused into it that a box of its label vouched for. unverified: known only
    from a prior map (a contextual video), not detected live yet. contact_range_m: the
    points are a ground-contact stand-in seen from this range (meters); None once depth
    has placed the object. view_range_m: the points are one view's that only stands in
    until a nearer one (a stand-in, or depth beyond ObjectMapConfig.provisional_beyond_m),
    seen from this range (meters); None once near depth has placed the object."""

    id: int
    points: np.ndarray
    feature: np.ndarray
    confidence: float
    label_counts: Counter[str] = field(default_factory=Counter)
    n_detections: int = 0
    n_in_view: int = 0
    n_missed: int = 0
    n_vouched_run: int = 0
    first_step: int = 0
    last_step: int = 0
    unverified: bool = False
    contact_range_m: float | None = None
    view_range_m: float | None = None

    @property
    def label(self) -> str:
        return self.label_counts.most_common(1)[0][0]

    @property
    def center(self) -> np.ndarray:
        return self.points.mean(axis=0)

    @property
    def bbox(self) -> tuple[np.ndarray, np.ndarray]:
        return self.points.min(axis=0), self.points.max(axis=0)

    def distance_xy_m(self, x_m: float, y_m: float) -> float:
        """Horizontal distance (meters) from (x, y) to the object's nearest point."""
        return float(np.min(np.hypot(self.points[:, 0] - x_m, self.points[:, 1] - y_m)))


def voxel_downsample(points: np.ndarray, voxel_m: float) -> np.ndarray:
    """One point (the mean) per occupied voxel."""
    if len(points) == 0:
        return points
    keys = np.floor(points / voxel_m).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    out = np.zeros((len(counts), 3))
    np.add.at(out, inv, points)
    return out / counts[:, None]


def _voxel_keys(points: np.ndarray, voxel_m: float) -> np.ndarray:
    k = np.floor(points / voxel_m).astype(np.int64) + (1 << 20)
    return np.unique((k[:, 0] << 42) | (k[:, 1] << 21) | k[:, 2])


_NEIGHBOURS = np.array(
    [(dx << 42) + (dy << 21) + dz for dx in (-1, 0, 1) for dy in (-1, 0, 1) for dz in (-1, 0, 1)],
    dtype=np.int64,
)


def geometric_overlap(a: np.ndarray, b: np.ndarray, voxel_m: float) -> float:
    """Fraction of the smaller cloud's voxels that touch (26-neighbourhood) the other's voxels.

    Partial views of one object share few exact voxels, so an IoU would split them; this
    overlap coefficient is 1 for a view contained in the object and 0 for disjoint objects.
    """
    ka, kb = _voxel_keys(a, voxel_m), _voxel_keys(b, voxel_m)
    if len(ka) == 0 or len(kb) == 0:
        return 0.0
    if len(ka) > len(kb):
        ka, kb = kb, ka
    dil = np.unique((kb[:, None] + _NEIGHBOURS[None, :]).ravel())
    return float(np.isin(ka, dil).mean())


class ObjectMap:
    """The fused objects of one episode or memory."""

    def __init__(self, config: ObjectMapConfig | None = None) -> None:
        self.config = config or ObjectMapConfig()
        self._objects: dict[int, MappedObject] = {}
        self._next_id = 0

    def __len__(self) -> int:
        return len(self._objects)

    def __iter__(self) -> Iterator[MappedObject]:
        return iter(list(self._objects.values()))

    def get(self, object_id: int) -> MappedObject | None:
        return self._objects.get(object_id)

    def remove(self, object_id: int) -> None:
        self._objects.pop(object_id, None)

    def similarity(self, obj: MappedObject, obs: ObjectObservation) -> float:
        """s = w_vis * S_vis + w_geo * S_geo (0 when the boxes are more than 0.5 m apart or
        S_vis is below min_visual)."""
        c = self.config
        # a stand-in is only as good as its range: it overlaps within a tolerance of it
        ranges = [r for r in (obj.contact_range_m, obs.contact_range_m) if r is not None]
        slack = c.contact_tolerance * max(ranges) if ranges else 0.0
        lo, hi = obj.bbox
        plo, phi = obs.points_world.min(axis=0), obs.points_world.max(axis=0)
        if (plo > hi + 0.5 + slack).any() or (phi < lo - 0.5 - slack).any():
            return 0.0
        s_vis = float(obj.feature @ obs.feature)
        if s_vis < c.min_visual:
            return 0.0
        s_geo = geometric_overlap(obj.points, obs.points_world, max(c.overlap_voxel_m, slack))
        return c.w_vis * s_vis + c.w_geo * s_geo

    def _best_match(self, obs: ObjectObservation) -> MappedObject | None:
        """The object obs associates with (similarity >= tau), if any."""
        best, best_s = None, -np.inf
        for o in self._objects.values():
            s = self.similarity(o, obs)
            if s > best_s:
                best, best_s = o, s
        return best if best is not None and best_s >= self.config.tau else None

    def _add(self, obs: ObjectObservation, labels: Counter[str], n: int, step: int) -> int:
        oid = self._next_id
        self._next_id += 1
        self._objects[oid] = MappedObject(
            oid,
            obs.points_world,
            obs.feature.copy(),
            obs.score,
            labels,
            n,
            0,
            0,
            step,
            step,
            contact_range_m=obs.contact_range_m,
            view_range_m=self._provisional_range(obs),
        )
        return oid

    def _fuse(
        self,
        best: MappedObject,
        obs: ObjectObservation,
        labels: Counter[str],
        n: int,
        points: tuple[np.ndarray, float | None, float | None],
    ) -> None:
        """Merge n detections' worth of obs into best (feature weighted by counts), with
        points (with their stand-in and provisional ranges) as the caller chose them."""
        best.feature = normalize(best.feature * best.n_detections + obs.feature * n).astype(
            np.float32
        )
        best.points, best.contact_range_m, best.view_range_m = points
        best.confidence = max(best.confidence, obs.score)
        best.label_counts.update(labels)
        best.n_detections += n

    def _provisional_range(self, obs: ObjectObservation) -> float | None:
        """The range (meters) of a view whose points only stand in until a nearer view:
        a ground-contact stand-in's, or a depth view's beyond provisional_beyond_m; None
        for near depth."""
        if obs.contact_range_m is not None:
            return obs.contact_range_m
        far = self.config.provisional_beyond_m
        r = obs.view_range_m
        return r if far is not None and r is not None and r > far else None

    def _fused_points(
        self, best: MappedObject, obs: ObjectObservation
    ) -> tuple[np.ndarray, float | None, float | None]:
        """Points, stand-in range and provisional range after merging obs into best:
        near depth over provisional views (stand-ins, far depth), nearer provisional views
        over farther ones (their error grows with range), union of near depths."""
        mine, theirs = best.view_range_m, self._provisional_range(obs)
        if theirs is not None:
            if mine is None or theirs > mine + 0.25:
                return best.points, best.contact_range_m, mine
            return obs.points_world, obs.contact_range_m, theirs
        if mine is not None:
            return obs.points_world, None, None
        c = self.config
        merged = voxel_downsample(np.vstack([best.points, obs.points_world]), c.voxel_m)
        if len(merged) > c.max_points:
            merged = merged[np.linspace(0, len(merged) - 1, c.max_points).astype(np.int64)]
        return merged, None, None

    def update(self, observations: list[ObjectObservation], step: int) -> list[int]:
        """Associate and fuse; returns the object id each observation went to (-1 if too small)."""
        c = self.config
        ids = []
        for obs in observations:
            pts = voxel_downsample(obs.points_world, c.voxel_m)
            if len(pts) < c.min_points:
                ids.append(-1)
                continue
            obs = replace(obs, points_world=pts)
            best = self._best_match(obs)
            if best is None:
                ids.append(self._add(obs, Counter({obs.label: 1}), 1, step))
                continue
            # a prior's points are only as good as the transform that attached it (off by
            # the video's drift): the first live sighting places the object in the robot's
            # own frame, where it stops, and the video's points go
            points = (
                (obs.points_world, obs.contact_range_m, self._provisional_range(obs))
                if best.unverified
                else self._fused_points(best, obs)
            )
            self._fuse(best, obs, Counter({obs.label: 1}), 1, points)
            best.last_step = step
            best.unverified = False
            ids.append(best.id)
        return ids

    def absorb(
        self, objects: Iterable[MappedObject], T_dst_src: np.ndarray, step: int
    ) -> list[int]:
        """Moved copies of another map's objects (T_dst_src, 4x4), fused with a matching
        object here by the same association rule as detections, else added. The copies are
        unverified and their in-view counters start at zero, so only what the robot sees
        decides whether they are confirmed; the sources are left unchanged. A copy that fuses
        with an object the robot has seen (placed by depth or by a ground-contact stand-in)
        adds its feature and counts, not its points; an unverified object's points give way
        to the first live detection of it. Returns the ids."""
        ids = []
        for src in objects:
            pts = src.points @ T_dst_src[:3, :3].T + T_dst_src[:3, 3]
            obs = ObjectObservation(
                src.label,
                src.confidence,
                pts,
                src.feature,
                src.contact_range_m,
                view_range_m=src.view_range_m,
            )
            best = self._best_match(obs)
            if best is None:
                oid = self._add(obs, Counter(src.label_counts), src.n_detections, step)
                self._objects[oid].unverified = True
                ids.append(oid)
                continue
            # an object the robot has seen keeps its own points (see update), a ground-contact
            # stand-in too: its error is a tenth of its range, the video's is its drift
            points = (
                (best.points, best.contact_range_m, best.view_range_m)
                if not best.unverified
                else self._fused_points(best, obs)
            )
            self._fuse(best, obs, src.label_counts, src.n_detections, points)
            ids.append(best.id)
        return ids

    def note_visibility(
        self, in_view: set[int], detected: set[int], vouched: set[int] | None = None
    ) -> None:
        """Count, for objects that should be visible now, whether they were detected:
        detected ones had a detection fused in; vouched ones lie under a box of their label
        (objects_under_boxes), which is no miss for up to config.max_vouched_run frames
        since a detection was last fused into the object."""
        cap = self.config.max_vouched_run
        for oid in in_view:
            o = self._objects.get(oid)
            if o is None:
                continue
            o.n_in_view += 1
            if oid in detected:
                o.n_vouched_run = 0
            elif vouched is not None and oid in vouched and (cap is None or o.n_vouched_run < cap):
                o.n_vouched_run += 1
            else:
                o.n_missed += 1


def objects_in_view(
    objects: Iterable[MappedObject],
    point_map: PointMap,
    T_world_cam: np.ndarray,
    intrinsics: CameraIntrinsics,
    max_range_m: float = 4.0,
    hidden_margin_m: float = 0.25,
    min_inside: float = 0.6,
    min_area_frac: float = 0.01,
    hidden_in_map: Callable[[np.ndarray], bool] | None = None,
) -> set[int]:
    """Ids of the objects whose centre projects into the image (10% border excluded), in
    front within max_range_m, at least min_inside of whose points project into the image
    (a detector misses an object cut off by the frame, e.g. a bed seen from beside it: such
    misses rejected true goals on arrival), whose points' projection spans at least
    min_area_frac of the image (a detector often misses what is small in view: a bed across
    the room, under 2,000 pixels of a 640x480 view, missed four frames in a row, was
    rejected as a false positive while the robot walked up to it), and unoccluded: the
    depth seen at the centre's pixel is not more than hidden_margin_m in front of the
    object's nearest point.
    (Comparing with the centre instead let a wall between the robot and an object count as
    a view of it, so an object only a video showed was rejected for not being detected
    through the wall.) Where that pixel's depth is not confident (monocular depth is
    trusted on a few percent of the pixels), hidden_in_map, when given, decides from the
    map: called with the world (x, y) of the object's nearest point, True when an obstacle
    lies between. (A true goal seen round a wall was counted missed in every frame and
    rejected as a false positive, seed-105-0-000, `rgb`.)"""
    T_cam_world = np.linalg.inv(T_world_cam)
    R, t = T_cam_world[:3, :3], T_cam_world[:3, 3]
    intr = intrinsics
    s = point_map.stride
    h, w = point_map.confidence.shape
    out = set()
    for o in objects:
        pc = R @ o.center + t
        if not 0.3 < pc[2] < max_range_m:
            continue
        u, v = intr.project(pc[None])[0]
        if not (
            0.1 * intr.width <= u < 0.9 * intr.width and 0.1 * intr.height <= v < 0.9 * intr.height
        ):
            continue
        pts = o.points @ R.T + t
        inside = intr.in_image(pts)
        if int(inside.sum()) < max(1.0, min_inside * len(pts)):
            continue
        du, dv = np.ptp(intr.project(pts[inside]), axis=0)
        if du * dv < min_area_frac * intr.width * intr.height:
            continue
        r, c = min(int(v / s), h - 1), min(int(u / s), w - 1)
        z = pts[:, 2]
        front = z > 0.1
        if point_map.confidence[r, c] >= CONFIDENCE_THRESHOLD:
            nearest = float(z[front].min()) if front.any() else float(pc[2])
            if point_map.points_cam[r, c, 2] + hidden_margin_m < nearest:
                continue  # something nearer hides it
        elif hidden_in_map is not None:
            near = o.points[int(np.argmin(np.where(front, z, np.inf)))] if front.any() else o.center
            if hidden_in_map(near[:2]):
                continue
        out.add(o.id)
    return out


def objects_under_boxes(
    objects: Iterable[MappedObject],
    candidates: set[int],
    detections: Sequence[Detection],
    T_world_cam: np.ndarray,
    intrinsics: CameraIntrinsics,
    image_size_px: tuple[int, int],
) -> set[int]:
    """Ids among candidates whose centre projects inside the box of a detection with the
    object's label (boxes in pixels of an image_size_px = (width, height) frame). Such a
    frame is no evidence against the object even when the detection's points went to
    another object or to none: depth that puts one sofa's points in two places, or too
    little trusted depth in the box, must not count as a miss."""
    if not candidates or not detections:
        return set()
    T_cam_world = np.linalg.inv(T_world_cam)
    R, t = T_cam_world[:3, :3], T_cam_world[:3, 3]
    intr = intrinsics.scaled(*image_size_px)
    out = set()
    for o in objects:
        if o.id not in candidates:
            continue
        pc = R @ o.center + t
        if pc[2] <= 0.1:
            continue
        u, v = intr.project(pc[None])[0]
        label = o.label
        if any(
            d.label == label
            and d.box_xyxy[0] <= u <= d.box_xyxy[2]
            and d.box_xyxy[1] <= v <= d.box_xyxy[3]
            for d in detections
        ):
            out.add(o.id)
    return out
