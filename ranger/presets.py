"""Named configurations (presets) and the factory that assembles a navigator from one.

- ``privileged``: the simulator's true depth and pose (L3MVN-style RGB + depth + pose) with
  RANGER's full hierarchical planner; perception from the simulator's semantic sensor.
- ``privileged-nearest-frontier``: the same with nearest-frontier exploration (ablation of
  the high-level planner).
- ``privileged-oracle-frontier``: the same with frontiers scored by the true path to the
  goal through them (an upper bound: what a perfect value map could give; evaluation only,
  it reads the simulator's geodesic distances).
- ``random``: a random walk that calls stop at random (the floor).
- ``rgb``: RGB-only geometry (planar keyframe SLAM from the camera alone, metric scale from
  the floor, plane-sweep depth; geometry/rgb/) and the floor scan (mapping/floor_scan.py:
  free floor and obstacles' feet from a floor mask in every frame) with the full planner;
  perception (and the floor mask, with its noise model) from the simulator's semantic
  sensor.
- ``rgb-nearest-frontier``: the same with nearest-frontier exploration.
- ``rgb-no-floor-scan``: ``rgb`` mapping from monocular depth alone (ablation of the scan).
- ``rgb-dead-reckoning``: the commanded actions integrated with no visual correction
  (ablation of the tracking; depth still from the plane sweep).
- ``paper``: true depth + pose with the paper's perception models (GroundingDINO-tiny,
  SlimSAM, CLIP ViT-B/32 through transformers) on keyframes only; needs their weights
  (``ranger models fetch --preset paper``).
- ``paper-rgb``: the paper's models on RGB-only geometry (what runs on a camera-only robot).

Perception is either the simulator's semantic sensor (SimPerceptionConfig, "sim") or real
models (ModelPerceptionConfig, named presets in perception/models/config.py).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from enum import StrEnum
from types import MappingProxyType
from typing import Protocol

from ranger.camera import CameraIntrinsics
from ranger.context.access import VideoInputs
from ranger.context.video import VideoStream
from ranger.envs.base import Environment
from ranger.envs.sim.categories import DISTRACTOR_CATEGORIES, OBJECTNAV_CATEGORIES
from ranger.envs.sim.env import SimEnv, SimWorld, TrueGoalDistance
from ranger.envs.sim.video import TourPlayback
from ranger.geometry.base import GeometryBackend
from ranger.geometry.depth_pose import DepthPoseGeometry, DepthPoseSource
from ranger.geometry.privileged import PrivilegedGeometry, PrivilegedGeometryConfig
from ranger.geometry.rgb.slam import MonocularSlam, MonocularSlamConfig
from ranger.mapping.grids import DEPTH_IGNORED
from ranger.navigator import Navigator, NavigatorConfig, NavigatorSettings
from ranger.perception.base import Perception
from ranger.perception.models.config import MODEL_PERCEPTION_PRESETS, ModelPerceptionConfig
from ranger.perception.models.loading import DeviceChoice
from ranger.perception.sim_sensor import SimPerceptionConfig
from ranger.perception.text_encoder import MiniLMTextEncoder
from ranger.planning.high_level import FrontierChoice


class RobotWithDepth(Environment, DepthPoseSource, Protocol):
    """A robot environment that also serves depth and odometry per frame."""


class GeometryKind(StrEnum):
    PRIVILEGED = "privileged"  # the simulator's true depth and pose (a robot: its own)
    RGB = "rgb"  # monocular SLAM from the RGB frames alone


@dataclass(frozen=True)
class Preset:
    """A named, complete configuration."""

    name: str
    description: str
    geometry: GeometryKind = GeometryKind.PRIVILEGED
    perception: SimPerceptionConfig | ModelPerceptionConfig = field(
        default_factory=SimPerceptionConfig
    )
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    geometry_config: PrivilegedGeometryConfig = field(default_factory=PrivilegedGeometryConfig)
    slam: MonocularSlamConfig = field(default_factory=MonocularSlamConfig)

    def __post_init__(self) -> None:
        if self.needs_ground_truth and self.geometry != GeometryKind.PRIVILEGED:
            # the truth is in the world frame, which only true poses share
            raise ValueError(f"preset {self.name!r}: the oracle frontier needs true poses")

    @property
    def needs_ground_truth(self) -> bool:
        """Whether the planner reads the goal's true distance (an evaluation bound, which
        runs on the simulator only, with the episode's goal category)."""
        return self.navigator.planner.frontier_choice == FrontierChoice.ORACLE

    def geometry_for(self, env: Environment, intrinsics: CameraIntrinsics) -> GeometryBackend:
        """The RGB-only backend of an RGB preset (privileged presets need a depth source:
        see build_sim_navigator and build_robot_navigator)."""
        if self.geometry != GeometryKind.RGB:
            raise ValueError(f"preset {self.name!r} does not use RGB-only geometry")
        return MonocularSlam(intrinsics, env.camera_height_m, self.slam)


VOCABULARY: tuple[str, ...] = OBJECTNAV_CATEGORIES + tuple(
    c for c in DISTRACTOR_CATEGORIES if c not in ("door", "window")
)

_BASE = NavigatorConfig(settings=NavigatorSettings(vocabulary=VOCABULARY))
# the models are too slow for every frame; the paper runs them on keyframes
_PAPER = replace(
    _BASE,
    settings=replace(_BASE.settings, perceive_every_frame=False),
    memory=replace(_BASE.memory, keep_images=True),
)


def _monocular(nav: NavigatorConfig, floor_scan: bool = False) -> NavigatorConfig:
    """A navigator configuration for RGB-only geometry. Monocular depth is noisier than a
    depth sensor: a thicker floor band, more hits per obstacle cell, a shorter range (depth
    error grows with the square of the distance), a detection's points kept near its median
    depth, an arrival at an object checked by its foot (see ground_contact) and, when the
    foot does not confirm it, the object approached closer (0.6 m instead of 0.8 m: objects
    are mapped from the near surface that monocular depth sees; 0.8 m alone, tried with
    three other changes, stopped 2 of 31 episodes short of the success range); detections
    with too little trusted depth (turning in place gives none) are placed by where they
    touch the floor. floor_scan: the floor seen in each image column also maps free space
    and obstacles' feet (needs a floor segmenter, which the simulator's semantic sensor has
    and the model presets do not yet); depth then maps obstacles only up to 3 m, and not on
    floor that the scans saw free far more often than depth put points there
    (GridConfig.floor_veto)."""
    return replace(
        nav,
        grid=replace(
            nav.grid,
            obstacle_band_m=(0.12, 1.5),
            floor_tolerance_m=0.08,
            min_hits=3,
            # with the floor scan mapping free floor and walls' feet out to 4 m, depth is
            # needed only near by, where its error is smaller
            max_range_m=3.0 if floor_scan else 4.0,
            stood_margin_m=0.06 if floor_scan else None,
            floor_veto=0.5 if floor_scan else None,
            detected_depth_votes=floor_scan,
        ),
        settings=replace(
            nav.settings,
            mask_depth_band=0.2,
            # then depth ignored: the floor scan's walls and the bumps remain
            stuck_min_hits=(10, DEPTH_IGNORED) if floor_scan else (),
            blocked_arc_deg=90.0 if floor_scan else 0.0,
            initial_floor_scan_turns=11 if floor_scan else 0,
            explore_pitch_rad=-math.radians(30.0) if floor_scan else 0.0,
        ),
        # the floor scan maps an object's foot as obstacles apart from the points depth
        # placed on it (a bed's top, a sofa's back): those must not hide it from the approach
        planner=replace(
            nav.planner,
            approach_closer_m=0.6,
            own_margin_m=0.3 if floor_scan else nav.planner.own_margin_m,
        ),
        # views of one object placed up to ~0.3 m apart (depth and pose error) are one
        # object; depth from beyond 2.5 m (where a contact seen on the floor places better,
        # below) stands in until a nearer view: what it bled onto the furniture in front
        # of an object stayed with it for good (seed-103-0-003)
        objects=replace(nav.objects, overlap_voxel_m=0.25, provisional_beyond_m=2.5),
        # beyond 2.5 m a contact seen on the floor places an object better than depth does
        contact=replace(nav.contact, enabled=True, place_beyond_m=2.5 if floor_scan else None),
        floor_scan=replace(nav.floor_scan, enabled=floor_scan),
        # paths keep off the obstacles where they can: a monocular map's walls are a few
        # centimetres off, and the shortest path hugs the inflated ones (bumps). A robot
        # that reaches nothing squeezes through 0.34 m gaps before 0.30 m ones: depth's
        # speckles leave gaps the body cannot take, and a way through one that opened and
        # closed from step to step turned the robot back and forth (seed-107-0-003)
        local=replace(
            nav.local,
            clearance_ramp_m=0.15,
            clearance_min_speed=0.5,
            relaxed_radii_m=(0.17, 0.15),
        ),
    )


_RGB = _monocular(_BASE, floor_scan=True)
# true depth puts an object's points on its surface, and the success range is 1 m from the
# object (DESIGN.md): stopping 0.9 m from the points is inside it with room for a depth
# sensor's noise, and every meter not walked counts in SPL. Monocular depth keeps 0.8 m
# (0.95 m there added steps: the arrival check by the foot steps closer more often)
_TRUE_DEPTH = replace(_BASE, planner=replace(_BASE.planner, approach_m=0.9))

PRESETS: Mapping[str, Preset] = MappingProxyType(
    {
        "privileged": Preset(
            "privileged", "true depth + pose, full hierarchical planner", navigator=_TRUE_DEPTH
        ),
        "privileged-nearest-frontier": Preset(
            "privileged-nearest-frontier",
            "true depth + pose, nearest-frontier exploration (planner ablation)",
            navigator=replace(
                _TRUE_DEPTH,
                planner=replace(_TRUE_DEPTH.planner, frontier_choice=FrontierChoice.NEAREST),
            ),
        ),
        "privileged-oracle-frontier": Preset(
            "privileged-oracle-frontier",
            "true depth + pose, frontiers scored by the true distance to the goal (upper "
            "bound of the value map; evaluation only)",
            navigator=replace(
                _TRUE_DEPTH,
                planner=replace(_TRUE_DEPTH.planner, frontier_choice=FrontierChoice.ORACLE),
            ),
        ),
        "random": Preset(
            "random",
            "random walk with random stops (floor)",
            navigator=replace(_BASE, settings=replace(_BASE.settings, random_policy=True)),
        ),
        "rgb": Preset(
            "rgb",
            "RGB-only geometry (monocular SLAM) and the floor scan, full planner",
            GeometryKind.RGB,
            navigator=_RGB,
        ),
        "rgb-nearest-frontier": Preset(
            "rgb-nearest-frontier",
            "RGB-only geometry, nearest-frontier exploration (planner ablation)",
            GeometryKind.RGB,
            navigator=replace(
                _RGB, planner=replace(_RGB.planner, frontier_choice=FrontierChoice.NEAREST)
            ),
        ),
        "rgb-no-floor-scan": Preset(
            "rgb-no-floor-scan",
            "RGB-only geometry mapping from monocular depth alone (floor-scan ablation), "
            "full planner",
            GeometryKind.RGB,
            navigator=_monocular(_BASE),
        ),
        "rgb-dead-reckoning": Preset(
            "rgb-dead-reckoning",
            "commanded actions only, no visual correction (tracking ablation), full planner",
            GeometryKind.RGB,
            navigator=_RGB,
            slam=MonocularSlamConfig(visual_correction=False, loop_closure=False),
        ),
        "paper": Preset(
            "paper",
            "true depth + pose, GroundingDINO + SlimSAM + CLIP on keyframes, full planner",
            perception=MODEL_PERCEPTION_PRESETS["paper"],
            navigator=_PAPER,
        ),
        "paper-rgb": Preset(
            "paper-rgb",
            "RGB-only geometry, GroundingDINO + SlimSAM + CLIP on keyframes, full planner",
            GeometryKind.RGB,
            perception=MODEL_PERCEPTION_PRESETS["paper"],
            navigator=_monocular(_PAPER),
        ),
    }
)


def get_preset(name: str) -> Preset:
    """The preset called name; unknown names raise ValueError listing the known ones."""
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"unknown preset {name!r}; known: {', '.join(PRESETS)}") from None


def configure_models(
    preset: Preset,
    detector: str | None = None,
    segmenter: str | None = None,
    embedder: str | None = None,
    offline: bool | None = None,
    device: str | None = None,
) -> Preset:
    """A model preset with other model ids / folders, offline flag or device (auto, cpu,
    cuda); None keeps what the preset has. Presets without models are returned unchanged
    unless a model is named, which raises ValueError."""
    p = preset.perception
    if not isinstance(p, ModelPerceptionConfig):
        if detector or segmenter or embedder:
            raise ValueError(
                f"preset {preset.name!r} uses the simulator's semantic sensor; model ids apply to model presets such as 'paper'"
            )
        return preset
    rt = p.runtime
    if offline is not None:
        rt = replace(rt, offline=offline)
    if device is not None:
        try:
            rt = replace(rt, device=DeviceChoice(device))
        except ValueError:
            raise ValueError(f"device must be one of auto, cpu, cuda; got {device!r}") from None
    return replace(preset, perception=p.with_models(detector, segmenter, embedder, rt))


def build_perception(
    preset: Preset, env: SimEnv, text: MiniLMTextEncoder, seed: int = 0
) -> Perception:
    """The preset's perception for a simulator episode (models load here, once)."""
    if isinstance(preset.perception, ModelPerceptionConfig):
        return preset.perception.setup()
    return preset.perception.setup(env.privileged, text, seed)


def build_sim_navigator(
    preset: Preset,
    env: SimEnv,
    text: MiniLMTextEncoder,
    seed: int = 0,
    perception: Perception | None = None,
    goal_category: str | None = None,
) -> Navigator:
    """Assemble a navigator for the built-in simulator from a preset. Model perception can
    be passed in to share loaded models between episodes; the simulator's semantic sensor is
    bound to one environment and always built here. goal_category: the episode's goal, which
    a preset that needs ground truth (the oracle frontier) must be given."""
    goal_distance = None
    if preset.needs_ground_truth:
        if goal_category is None or not env.world.goal(goal_category).present:
            raise ValueError(
                f"preset {preset.name!r} is an evaluation bound that reads the true distance "
                "to the goal: it needs a category with a reachable object in this scene as "
                f"the goal (got {goal_category!r}), as `ranger eval`'s episodes have"
            )
        goal_distance = TrueGoalDistance(env.world, goal_category)
    geometry: GeometryBackend
    if preset.geometry == GeometryKind.RGB:
        geometry = preset.geometry_for(env, env.intrinsics)
    else:
        geometry = PrivilegedGeometry(env.privileged, env.intrinsics, preset.geometry_config)
    if perception is None or isinstance(preset.perception, SimPerceptionConfig):
        perception = build_perception(preset, env, text, seed)
    cfg = replace(preset.navigator, settings=replace(preset.navigator.settings, seed=seed))
    return Navigator.with_perception(env, geometry, perception, cfg, goal_distance=goal_distance)


def build_robot_navigator(
    preset: Preset,
    env: Environment | RobotWithDepth,
    perception: Perception | None = None,
    seed: int = 0,
    step: tuple[float, float] | None = None,
) -> Navigator:
    """A navigator for a real robot (e.g. over the HTTP bridge): RGB presets need only its
    camera; the others need a robot that serves depth and odometry. Perception comes from
    the preset's models unless given; the simulator's semantic sensor does not exist on a
    robot, so sim presets need perception passed in. step: the robot's forward step (m) and
    turn (degrees), the motion prior of RGB-only tracking (default: Habitat's 0.25 m, 30)."""
    if perception is None:
        if not isinstance(preset.perception, ModelPerceptionConfig):
            raise ValueError(
                f"preset {preset.name!r} perceives through the simulator's semantic sensor, which a robot does not have; use a model preset such as 'paper'"
            )
        perception = preset.perception.setup()
    intr = env.intrinsics
    if intr is None:
        env.observe()  # an unannounced camera is sized from its first frame
        intr = env.intrinsics
    assert intr is not None
    geometry: GeometryBackend
    if preset.geometry == GeometryKind.RGB:
        if step is not None:
            motion = replace(preset.slam.motion, forward_m=step[0], turn_rad=math.radians(step[1]))
            preset = replace(preset, slam=replace(preset.slam, motion=motion))
        geometry = preset.geometry_for(env, intr)
    elif isinstance(env, DepthPoseSource):
        geometry = DepthPoseGeometry(env, intr, env.camera_height_m, preset.geometry_config)
    else:
        raise ValueError(
            f"preset {preset.name!r} needs depth and odometry from the robot; use an RGB preset such as 'paper-rgb' for a camera-only robot"
        )
    cfg = replace(preset.navigator, settings=replace(preset.navigator.settings, seed=seed))
    return Navigator.with_perception(env, geometry, perception, cfg, intr)


class SimVideoAdapter:
    """Videos on the built-in simulator (VideoAdapter): the semantic sensor, and the
    privileged presets' geometry, read the tour's recorded poses (``<video>.poses.json``,
    written by ``ranger sim video``); the RGB presets' geometry reads only the frames."""

    def __init__(
        self, preset: Preset, world: SimWorld, text: MiniLMTextEncoder, seed: int = 0
    ) -> None:
        self._preset = preset
        self._world = world
        self._text = text
        self._seed = seed

    def inputs(self, stream: VideoStream) -> VideoInputs:
        p = self._preset
        # the RGB geometry reads only the frames: the semantic sensor's ground truth can be
        # cast at every second pixel (a quarter of the rays, the largest part of a preview)
        stride = 2 if p.geometry == GeometryKind.RGB else 1
        try:
            playback = TourPlayback.for_video(self._world, stream.source, stride)
        except ValueError as err:
            raise ValueError(
                f"{err} (the simulator's semantic sensor needs the tour's poses file beside the video)"
            ) from None
        perception = (
            p.perception.setup(playback, self._text, self._seed)
            if isinstance(p.perception, SimPerceptionConfig)
            else None
        )
        geometry: GeometryBackend | None = None
        if p.geometry != GeometryKind.RGB:
            intr = self._world.renderer.intrinsics
            geometry = DepthPoseGeometry(
                playback, intr, self._world.config.agent.camera_height_m, p.geometry_config
            )
        return VideoInputs(playback.follow(stream), perception, geometry)
