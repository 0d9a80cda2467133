"""Placing a detection on the floor where depth has none (the ground-contact prior).

Monocular depth needs a baseline, and turning in place (how every search starts) gives
none, so a detected chair often has no trusted depth pixel at all. Most things a robot is
sent to stand on the floor, and the floor is known (the camera's height above it is): the
ray through the lowest pixel of the detection's mask meets the floor where the object
touches it. The mask is then stood up as a vertical slab at that depth. This is a
stand-in for the object's near face, to head for; a depth-backed view replaces it (see
ObjectMap.update).

The estimate is wrong when the mask's lowest pixel is not a floor contact: an object cut
off by the image's bottom edge (refused here), one occluded at its foot, or one standing on
furniture (a monitor on a desk is placed too far). Its range error grows with distance, so
estimates are refused beyond max_range_m and nearer views supersede farther ones.

Where the floor is seen right below the mask, the contact is real: only such contacts
are kept for the arrival check (the lowest pixel of a monitor on a stand meets the floor
metres behind it), and they also check the depth: an object cannot stand on the floor at
4 m with its points at 1 m. Plane-sweep depth on a textureless surface can match
something else with confidence, and a sofa 4.4 m away was mapped 1 m from the robot,
which walked up to the phantom and stopped there (`depth_contradicts_contact`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ranger.camera import CameraIntrinsics


@dataclass(frozen=True)
class GroundContactConfig:
    """enabled: use the prior for detections with too little trusted depth;
    min_range_m / max_range_m: horizontal distances (meters) at which a contact is believed;
    bottom_margin_frac: a mask reaching this close (fraction of the image height) to the
    image's bottom edge is cut off, its contact unseen; contact_rows_frac: the mask pixels
    this close (fraction of its height) to its lowest row give the contact column;
    stride_px: slab point spacing (camera pixels) when the frame has no point map;
    close_in_m / forward_step_m / max_close_rounds: a robot that reached an object by the
    map looks down at it and, when it sees its floor contact farther than close_in_m, steps
    forward (forward_step_m a step) until it is about that far; at most max_close_rounds
    looks per target (ObjectNav's success range is 1 m from the object's footprint, and
    the seen contact lies at or behind its near edge: in 97 sightings over 44 `rgb`
    episodes it read 0.01-2.3 m farther, median 0.22 m, never nearer, so a contact at
    1.0 m is in range; 0.9 m had robots already in range step closer or go round);
    face_foot_rad: before those steps, turn to the contact when it lies more than this off
    the heading (half a 30-degree turn; None: step along the heading,
    which passes a contact seen off to the side); foot_memory_steps / foot_bearing_rad: the
    contact it goes by is the latest one seen in the last foot_memory_steps steps within
    foot_bearing_rad of its heading, of the target or of anything detected with the target's
    label, or within own_foot_bearing_rad for the target's own (wider than half the camera's
    field of view, 39.5 degrees in the simulator: a wide object faced at its centre from
    near by shows its nearest foot at the picture's edge; other detections with its label
    there are often other things, a picture taken for a tv monitor);
    depth_contact_ratio / floor_below_frac: a mask with floor below it (at least half of
    its lowest row's columns, within floor_below_frac of the image height) whose depth
    median is under depth_contact_ratio of its contact's depth is placed by the contact
    (the depth matched something else: overhangs such as a table top reach nowhere near
    a third of the way in); place_beyond_m: a mask with floor below it whose contact lies
    farther than this (horizontal meters) is placed by the contact even where depth has
    points (None: depth first at any range). Monocular depth's error grows with the square
    of the range, the contact's with the range: over 137 depth and 54 contact placements of
    goal objects in ten held-out `rgb` episodes (contacts where depth had too little or was
    contradicted), the depth ones 2.5-3.5 m away had 63% of their points within 0.1 m of
    the object (in 24% a tenth of the points lay more than 0.5 m off), beyond 4.5 m 38%
    (79%), and the contact ones 74-98% at every range (0-11%)."""

    enabled: bool = False
    min_range_m: float = 0.3
    max_range_m: float = 5.0
    bottom_margin_frac: float = 0.02
    contact_rows_frac: float = 0.05
    stride_px: int = 4
    close_in_m: float = 1.0
    forward_step_m: float = 0.25
    max_close_rounds: int = 2
    face_foot_rad: float | None = math.radians(15.0)
    foot_memory_steps: int = 8
    foot_bearing_rad: float = math.radians(35.0)
    own_foot_bearing_rad: float = math.radians(45.0)
    depth_contact_ratio: float = 0.65
    floor_below_frac: float = 0.02
    place_beyond_m: float | None = None


@dataclass(frozen=True)
class FloorContact:
    """Where a detection's mask meets the floor: horizontal range (meters) from the camera,
    the contact's depth along the optical axis (meters), at which its slab stands, and its
    world (x, y) in meters."""

    range_m: float
    depth_m: float
    xy_m: tuple[float, float]


@dataclass(frozen=True)
class SeenFoot:
    """A floor contact seen at a step: world (x, y) in meters, the detection's label and the
    mapped object it went to."""

    object_id: int
    label: str
    xy_m: tuple[float, float]
    step: int


def find_floor_contact(
    mask: np.ndarray,
    intrinsics: CameraIntrinsics,
    T_world_cam: np.ndarray,
    floor_z_m: float,
    config: GroundContactConfig,
) -> FloorContact | None:
    """Where the ray through the mask's lowest pixel meets the floor, or None when the
    contact is not seen (cut off by the image's bottom edge, at or above the horizon, or
    outside min_range_m..max_range_m).

    Args:
        mask: (H, W) bool detection mask at camera resolution (or a scaled copy).
        intrinsics: the camera.
        T_world_cam: (4, 4) camera-to-world pose, world z up (meters).
        floor_z_m: height of the floor in the world frame.
    """
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return None
    sy = intrinsics.height / mask.shape[0]
    sx = intrinsics.width / mask.shape[1]
    bottom = int(rows.max())
    if (bottom + 1) * sy >= intrinsics.height * (1.0 - config.bottom_margin_frac):
        return None  # cut off by the image's edge: the contact is below it
    span = max(1, bottom - int(rows.min()))
    near = rows >= bottom - max(1, int(config.contact_rows_frac * span))
    u = (float(np.median(cols[near])) + 0.5) * sx
    v = (bottom + 1.0) * sy  # the mask's lower edge
    ray_cam = np.array(
        [(u - intrinsics.cx) / intrinsics.fx, (v - intrinsics.cy) / intrinsics.fy, 1]
    )
    ray_w = T_world_cam[:3, :3] @ ray_cam
    if ray_w[2] >= -1e-6:
        return None  # at or above the horizon: it never meets the floor
    depth_m = float((floor_z_m - T_world_cam[2, 3]) / ray_w[2])  # the ray has z = 1
    range_m = float(depth_m * np.hypot(ray_w[0], ray_w[1]))
    if not config.min_range_m <= range_m <= config.max_range_m:
        return None
    x, y = T_world_cam[:2, 3] + depth_m * ray_w[:2]
    return FloorContact(range_m, depth_m, (float(x), float(y)))


def floor_below(mask: np.ndarray, floor_mask: np.ndarray, config: GroundContactConfig) -> bool:
    """Whether the floor is seen just below the mask's lowest row: in at least half of that
    row's columns, within floor_below_frac of the image height under it (the two masks may
    have different resolutions)."""
    rows, cols = np.nonzero(mask)
    if len(rows) == 0:
        return False
    fh, fw = floor_mask.shape
    sy, sx = fh / mask.shape[0], fw / mask.shape[1]
    bottom = int(rows.max())
    cs = np.unique((cols[rows == bottom] * sx).astype(np.int64).clip(0, fw - 1))
    r0 = int((bottom + 1) * sy)
    r1 = min(fh, r0 + max(1, round(config.floor_below_frac * fh)))
    if r0 >= fh:
        return False
    return bool(floor_mask[r0:r1, cs].any(axis=0).mean() >= 0.5)


def depth_contradicts_contact(
    depth_median_m: float,
    contact: FloorContact,
    mask: np.ndarray,
    floor_mask: np.ndarray | None,
    config: GroundContactConfig,
) -> bool:
    """True when the mask stands on floor that is seen below it and its depth median
    (meters along the optical axis) is under depth_contact_ratio of its contact's depth:
    the depth belongs to something else, and the contact places the object."""
    return (
        floor_mask is not None
        and depth_median_m < config.depth_contact_ratio * contact.depth_m
        and floor_below(mask, floor_mask, config)
    )


def foot_ahead(
    feet: Sequence[SeenFoot],
    x_m: float,
    y_m: float,
    yaw_rad: float,
    object_id: int,
    label: str,
    config: GroundContactConfig,
) -> SeenFoot | None:
    """The target's floor contact as seen from (x_m, y_m): the latest seen within
    max_range_m, of object_id within own_foot_bearing_rad of yaw_rad or of a detection
    labelled label within foot_bearing_rad (the nearest of those); None when there is none.

    Depth and pose error can map the object away from where it is seen, so that a look at it
    from near by starts another object; and the look down may miss it, after its foot was
    seen a step or two before. feet should hold the last foot_memory_steps steps."""
    best: tuple[int, int, float] | None = None
    found: SeenFoot | None = None
    hx, hy = math.cos(yaw_rad), math.sin(yaw_rad)
    own_cos, label_cos = math.cos(config.own_foot_bearing_rad), math.cos(config.foot_bearing_rad)
    for f in feet:
        own = f.object_id == object_id
        if not own and f.label != label:
            continue
        dx, dy = f.xy_m[0] - x_m, f.xy_m[1] - y_m
        r = math.hypot(dx, dy)
        # within the bearing of the heading: the cosine of the angle to it is larger
        if r > config.max_range_m or dx * hx + dy * hy < r * (own_cos if own else label_cos):
            continue
        key = (f.step, int(own), -r)
        if best is None or key > best:
            best, found = key, f
    return found


def stand_on_floor(
    mask: np.ndarray,
    contact: FloorContact,
    stride: int,
    intrinsics: CameraIntrinsics,
    T_world_cam: np.ndarray,
    floor_z_m: float,
) -> np.ndarray | None:
    """World points (N, 3) of the mask stood up as a vertical slab at the contact's depth,
    a point every stride camera pixels; None when no mask pixel is above the floor."""
    sy = intrinsics.height / mask.shape[0]
    sx = intrinsics.width / mask.shape[1]
    # camera pixels every stride, at the centres of the stride cells, looked up in the mask
    gv = np.arange(stride // 2, intrinsics.height, stride)
    gu = np.arange(stride // 2, intrinsics.width, stride)
    sub = mask[
        np.ix_(
            np.minimum((gv / sy).astype(int), mask.shape[0] - 1),
            np.minimum((gu / sx).astype(int), mask.shape[1] - 1),
        )
    ]
    gr, gc = np.nonzero(sub)
    if len(gr) == 0:
        return None
    pu = (gu[gc] + 0.5 - intrinsics.cx) / intrinsics.fx
    pv = (gv[gr] + 0.5 - intrinsics.cy) / intrinsics.fy
    pts_cam = np.stack([pu, pv, np.ones_like(pu)], 1) * contact.depth_m
    pts = pts_cam @ T_world_cam[:3, :3].T + T_world_cam[:3, 3]
    pts = pts[pts[:, 2] >= floor_z_m]  # pixels below the contact row lie under the floor
    return pts if len(pts) else None
