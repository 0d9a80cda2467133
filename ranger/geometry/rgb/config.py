"""Typed configuration of the RGB-only SLAM."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from ranger.geometry.base import CONFIDENCE_THRESHOLD
from ranger.geometry.rgb.depth import PlaneSweepConfig
from ranger.geometry.rgb.direct import DirectYawConfig
from ranger.geometry.rgb.features import FeatureConfig
from ranger.geometry.rgb.manhattan import ManhattanConfig
from ranger.geometry.rgb.planar import MotionModel
from ranger.geometry.rgb.pose import PoseSolverConfig
from ranger.geometry.rgb.pose_graph import PoseGraphConfig
from ranger.geometry.rgb.scale import FloorScaleConfig


def confidence(quality: np.ndarray) -> np.ndarray:
    """The maps' confidence (MASt3R's scale) of a plane-sweep depth of quality 0-1."""
    return (1.0 + 2.0 * quality).astype(np.float32)


#: the quality whose confidence reaches the maps' threshold (1.9)
MIN_QUALITY = (CONFIDENCE_THRESHOLD - 1.0) / 2.0


@dataclass(frozen=True)
class MonocularSlamConfig:
    """RGB-only geometry settings.

    Attributes:
        tracking_width_px / depth_width_px: internal resolutions for features and depth.
        visual_correction: False gives dead reckoning (the commanded actions only; the
            ablation), with depth still from the plane sweep.
        loop_closure: look for loops on each new keyframe.
        kf_match_frac: new keyframe when fewer of the keyframe's features stay matched.
        loop_match_frac: a loop candidate needs this share of its features matched.
        attach_inlier_ratio: relocalisation / loop needs this share of matches as inliers.
        min_inliers: fewer inliers means tracking is lost for that frame.
        guided_radius_px: search radius around the predicted position (tracking pixels).
        default_depth_m: depth assumed for features without one, to predict where they go.
        floor_hypothesis_m: features without depth whose ray meets the floor nearer than
            this are tracked as floor points (metric from the camera height) while fewer
            than min_depth_matches matches have a depth.
        floor_snap: depths within this fraction of the floor's along their ray are put on
            the floor in the point maps (farther ones are dropped).
        static_tolerance: a forward move after which the image changed by less than this
            (mean absolute grey levels) was blocked.
        lost_blocked_tolerance: a forward move whose tracking failed was blocked when the
            image, shifted back by its phase correlation (a blocked move still turns a
            degree or so), differs from the last one by less than this (mean absolute grey
            levels); otherwise the commanded step is assumed. Tracking fails most often
            against the wall the robot ran into, and walking the pose on by a step each
            bump moved the map's walls away from the real ones. In scene 4 ep 0 the blocked
            moves gave 0.9 (median; 95%: 3.5), the real ones at least 2.1 (5%: 4.1).
        tracked_blocked_tolerance / tracked_blocked_ratio: the same test, stricter, for a
            forward move that tracking followed (blocked below the tolerance, or below the
            ratio times the difference before the shift): against a near obstacle the
            tracked features are mostly far away, a step barely moves them, and the motion
            prior walks the pose on. In 8 bump-heavy episodes, traced before and after
            (864 forward moves), 49 blocked moves were tracked as a step; the real steps
            gave at least 2.5 (5%: 5.5) and a ratio of at least 0.53, and 36 of the 49 fall
            below either bound.
        refine_sources: re-fit each plane-sweep pair's relative heading and baseline
            direction on the matches between the two views.
        confirm_depth / confirm_tolerance: only depths that agree with the active
            keyframe's fused depth get a confidence that reaches the maps.
        recent_views: earlier frames kept as plane-sweep sources.
        max_keyframes: bound on the keyframes kept (the oldest are dropped).
        min_keyframe_features: a lost frame with this many features starts a new keyframe.
        min/max_source_baseline_m, max_source_angle_rad: which views can give depth.
        depth_sources: views swept against per frame.
        max_depth_m: farther points get no confidence.
        motion_gate_sigmas: a tracked pose further than this many prior sigmas from the
            commanded motion (beyond falling short, which a blocked move does) is not
            believed: the frame counts as lost and is relocalised.
        reloc_drift_sigma: a relocalised pose must lie within motion_gate_sigmas of the
            prediction, with this (forward m, left m, yaw rad) added in quadrature to the
            prior and the uncertainty gathered while lost: the drift that a relocalisation
            may legitimately take out. A wrong match otherwise throws the heading by tens
            of degrees (scene 0 ep 1: 18 deg after four frames lost on a turn) and every
            map cell seen afterwards lands in the wrong place.
        direct: the yaw of every turn from aligning its pictures (the prior the features
            refine, and the pose when they cannot be tracked).
        video_sigma / video_radius_px: frames without a command (a video) are predicted at
            constant velocity with this prior (forward m, left m, yaw rad) and matched
            within this radius (tracking pixels). The forward sigma is loose (0.30 m): a
            video's frames are kept by motion, 0.2-0.3 m apart on a walk, and a walk that
            starts after a turn in place is predicted at no motion at all; at 0.12 m such
            walks came out at a third of their length (scene 6's tour: 1.9 m as 0.73 m).
        video_turn_sigma_rad: the yaw prior of a video frame whose turn in place was
            measured from the pictures (direct, searched over video_sigma's yaw).
        video_sideways_carry: the part of the last frame's sideways motion that a video
            frame's prediction carries on (planar.constant_velocity): 0 predicts a walk
            along the heading. Carrying all of it, walks drifted 1 deg a frame in heading
            (tours of scenes 0-4: 3-4 cm sideways per 18 cm frame, where the camera moved
            straight ahead).
        manhattan: the heading from the building's square lines (rgb.manhattan), a tight
            yaw prior within its gate of the prediction, on a robot's frames; None for a
            place that is not built square. Off with visual_correction.
        video_manhattan: the same for a video's frames (video_config). On its own (with
            the 0.12 m forward sigma) it lowered the tours' heading error but not their
            position error, and the contextual episodes did worse; with the loose forward
            sigma the 30 contextual episodes with the video did better (docs/measurements.md,
            sessions 34 and 35).
    """

    tracking_width_px: int = 320
    depth_width_px: int = 160
    visual_correction: bool = True
    loop_closure: bool = True
    kf_match_frac: float = 0.333
    loop_match_frac: float = 0.1
    attach_inlier_ratio: float = 0.3
    min_inliers: int = 20
    guided_radius_px: float = 30.0
    lost_radius_px: float = 80.0
    default_depth_m: float = 2.5
    floor_hypothesis_m: float = 3.0
    min_depth_matches: int = 30
    static_tolerance: float = 1.5
    lost_blocked_tolerance: float = 2.5
    tracked_blocked_tolerance: float = 2.0
    tracked_blocked_ratio: float = 0.4
    floor_snap: float = 0.2
    confirm_depth: bool = True
    refine_sources: bool = True
    confirm_tolerance: float = 0.1
    recent_views: int = 30
    max_keyframes: int = 300
    min_source_baseline_m: float = 0.15
    max_source_baseline_m: float = 1.5
    max_source_angle_rad: float = math.radians(40.0)
    depth_sources: int = 2
    max_depth_m: float = 6.0
    min_keyframe_features: int = 100
    loop_min_gap: int = 8
    loop_radius_m: float = 3.0
    retrieval_candidates: int = 3
    motion_gate_sigmas: float = 3.0
    reloc_drift_sigma: tuple[float, float, float] = (0.2, 0.2, math.radians(3.0))
    video_sigma: tuple[float, float, float] = (0.30, 0.06, math.radians(8.0))
    video_radius_px: float = 50.0
    video_turn_sigma_rad: float = math.radians(2.0)
    video_sideways_carry: float = 0.0
    features: FeatureConfig = field(default_factory=FeatureConfig)
    solver: PoseSolverConfig = field(default_factory=PoseSolverConfig)
    sweep: PlaneSweepConfig = field(default_factory=PlaneSweepConfig)
    floor: FloorScaleConfig = field(default_factory=FloorScaleConfig)
    graph: PoseGraphConfig = field(default_factory=PoseGraphConfig)
    motion: MotionModel = field(default_factory=MotionModel)
    direct: DirectYawConfig = field(default_factory=DirectYawConfig)
    manhattan: ManhattanConfig | None = field(default_factory=ManhattanConfig)
    video_manhattan: ManhattanConfig | None = field(default_factory=ManhattanConfig)


def video_config(config: MonocularSlamConfig) -> MonocularSlamConfig:
    """The configuration of a SLAM that maps a video (frames without a command): config
    with video_manhattan for manhattan."""
    return replace(config, manhattan=config.video_manhattan)
