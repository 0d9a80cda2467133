"""The heading from a building's square lines (ranger.geometry.rgb.manhattan)."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from ranger.camera import CameraIntrinsics
from ranger.envs.base import Frame
from ranger.envs.sim.config import CameraConfig, SceneConfig, SimConfig
from ranger.envs.sim.env import SimWorld
from ranger.envs.sim.generator import generate_scene
from ranger.geometry.rgb.manhattan import (
    ManhattanConfig,
    building_orientation,
    gated_yaw,
    manhattan_reading,
    wrap_quarter,
)
from ranger.geometry.rgb.planar import PlanarPose

W, HGT = 320, 240
K = np.array([[200.0, 0.0, 160.0], [0.0, 200.0, 120.0], [0.0, 0.0, 1.0]])
CAM_H = 0.9


def _project(p: np.ndarray, yaw: float, pitch: float) -> np.ndarray | None:
    """Pixel of world point p (camera at (0, 0, CAM_H), OpenCV axes), None if behind."""
    f = np.array(
        [math.cos(yaw) * math.cos(pitch), math.sin(yaw) * math.cos(pitch), math.sin(pitch)]
    )
    r = np.array([math.sin(yaw), -math.cos(yaw), 0.0])
    d = np.cross(f, r)
    q = p - np.array([0.0, 0.0, CAM_H])
    x, y, z = q @ r, q @ d, q @ f
    if z < 0.3:
        return None
    return np.array([K[0, 0] * x / z + K[0, 2], K[1, 1] * y / z + K[1, 2]])


def _draw(segments: list[tuple[np.ndarray, np.ndarray]], yaw: float, pitch: float) -> np.ndarray:
    img = np.full((HGT, W), 200, np.uint8)
    for a, b in segments:
        # in short pieces, so that a line crossing behind the camera is still drawn in front
        for t in np.linspace(0.0, 1.0, 9)[:-1]:
            pa = _project(a + (b - a) * t, yaw, pitch)
            pb = _project(a + (b - a) * (t + 0.125), yaw, pitch)
            if pa is None or pb is None or np.abs(np.r_[pa, pb]).max() > 4 * W:
                continue
            cv2.line(img, tuple(np.rint(pa).astype(int)), tuple(np.rint(pb).astype(int)), 40, 2)
    return img


def _square_room(alpha: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Floor tiles and skirting boards of a room whose walls run at alpha (world)."""
    c, s = math.cos(alpha), math.sin(alpha)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    segs = []
    for v in np.arange(-4.0, 4.01, 0.5):
        segs.append((np.array([-4.0, v, 0.0]), np.array([4.0, v, 0.0])))
        segs.append((np.array([v, -4.0, 0.0]), np.array([v, 4.0, 0.0])))
    for z in (0.1, 1.6):
        for w in (-4.0, 4.0):
            segs.append((np.array([-4.0, w, z]), np.array([4.0, w, z])))
            segs.append((np.array([w, -4.0, z]), np.array([w, 4.0, z])))
    return [(R @ a, R @ b) for a, b in segs]


@pytest.mark.parametrize(
    ("yaw_deg", "pitch_deg", "alpha_deg"), [(0.0, 0.0, 0.0), (37.0, 0.0, 0.0), (-71.0, -30.0, 12.0)]
)
def test_square_lines_give_the_heading(yaw_deg: float, pitch_deg: float, alpha_deg: float) -> None:
    """A view of a square room gives its camera's yaw modulo 90 degrees, level or looking
    down, whatever way the building is turned."""
    yaw, pitch, alpha = (math.radians(v) for v in (yaw_deg, pitch_deg, alpha_deg))
    cfg = ManhattanConfig()
    reading = manhattan_reading(_draw(_square_room(alpha), yaw, pitch), K, pitch, cfg)
    assert reading is not None and reading.support > 0.5
    err = wrap_quarter(building_orientation(reading, yaw) - alpha)
    assert abs(math.degrees(err)) < 0.5


def test_lines_of_every_direction_give_no_reading() -> None:
    """A room that is not square (line directions spread evenly) gives no heading."""
    rng = np.random.default_rng(3)
    segs = []
    for _ in range(80):
        a = rng.uniform(0, math.pi)
        p = np.array([rng.uniform(1.0, 5.0), rng.uniform(-3.0, 3.0), 0.0])
        d = 0.6 * np.array([math.cos(a), math.sin(a), 0.0])
        segs.append((p - d, p + d))
    assert manhattan_reading(_draw(segs, 0.0, 0.0), K, 0.0, ManhattanConfig()) is None
    blank = np.full((HGT, W), 128, np.uint8)
    assert manhattan_reading(blank, K, 0.0, ManhattanConfig()) is None


def test_the_reading_moves_the_heading_only_within_its_gate() -> None:
    """Of the four headings 90 degrees apart the nearest the prediction is taken, and only
    within the gate: past it the reading may belong to a line that is not square."""
    cfg = ManhattanConfig(gate_rad=math.radians(8.0))
    yaw = math.radians(20.0)
    reading = manhattan_reading(_draw(_square_room(0.0), yaw, 0.0), K, 0.0, cfg)
    assert reading is not None
    for off_deg in (-6.0, 5.0):
        got = gated_yaw(0.0, reading, yaw + math.radians(off_deg), cfg)
        assert got is not None and abs(math.degrees(got - yaw)) < 0.5
    assert gated_yaw(0.0, reading, yaw + math.radians(12.0), cfg) is None
    # a prediction a whole quarter turn on: the candidate 90 degrees on
    got = gated_yaw(0.0, reading, yaw + math.pi / 2 + math.radians(3.0), cfg)
    assert got is not None and abs(math.degrees(got - yaw - math.pi / 2)) < 0.5


def test_a_rendered_home_gives_the_true_heading() -> None:
    """The simulator's homes are built square; its rendered views give the true yaw."""
    world = SimWorld(generate_scene(SceneConfig(seed=2)), SimConfig(camera=CameraConfig(640, 480)))
    K_sim = world.renderer.intrinsics.scaled(W, HGT).K
    rows, cols = np.nonzero(world.navgrid.navigable)
    rng = np.random.default_rng(0)
    errs = []
    for k in rng.choice(len(rows), 8, replace=False):
        x, y = world.navgrid.to_world(rows[k], cols[k])
        yaw = float(rng.uniform(-math.pi, math.pi))
        rgb = world.renderer.render(PlanarPose(float(x), float(y), yaw).T_world_cam(CAM_H)).rgb
        gray = cv2.resize(
            cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), (W, HGT), interpolation=cv2.INTER_AREA
        )
        reading = manhattan_reading(gray, K_sim, 0.0, ManhattanConfig())
        if reading is not None:
            errs.append(abs(math.degrees(building_orientation(reading, yaw))))
    assert len(errs) >= 6 and max(errs) < 1.0


def _intrinsics() -> CameraIntrinsics:
    return CameraIntrinsics(W, HGT, K[0, 0], K[1, 1], K[0, 2], K[1, 2])


def _frame(gray: np.ndarray, index: int) -> Frame:
    return Frame(np.repeat(gray[..., None], 3, axis=2), index * 0.1, index)
