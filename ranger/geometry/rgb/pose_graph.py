"""Keyframe pose graph (SE(2)) of sequential and loop-closure edges, optimised with GTSAM."""

from __future__ import annotations

from dataclasses import dataclass

import gtsam
import numpy as np

from ranger.geometry.rgb.planar import PlanarPose


@dataclass(frozen=True)
class PoseGraphConfig:
    """Edge sigmas: odometry per step between keyframes (m, rad) and loop closures."""

    odometry_sigma_m: float = 0.03
    odometry_sigma_rad: float = 0.02
    loop_sigma_m: float = 0.05
    loop_sigma_rad: float = 0.02


def _pose2(p: PlanarPose) -> gtsam.Pose2:
    return gtsam.Pose2(p.x_m, p.y_m, p.yaw_rad)


class PoseGraph:
    """Nodes are keyframe ids; the first node is anchored where it was created."""

    def __init__(self, config: PoseGraphConfig) -> None:
        self._cfg = config
        self._graph = gtsam.NonlinearFactorGraph()
        self._values = gtsam.Values()
        self._loops = 0

    @property
    def loop_count(self) -> int:
        return self._loops

    def __contains__(self, node: int) -> bool:
        return bool(self._values.exists(node))

    def add_node(self, node: int, pose: PlanarPose) -> None:
        first = self._values.size() == 0
        self._values.insert(node, _pose2(pose))
        if first:
            noise = gtsam.noiseModel.Diagonal.Sigmas(np.array([1e-4, 1e-4, 1e-5]))
            self._graph.add(gtsam.PriorFactorPose2(node, _pose2(pose), noise))

    def _between(self, a: int, b: int, pa: PlanarPose, pb: PlanarPose, sig: np.ndarray) -> None:
        rel = _pose2(pa).between(_pose2(pb))
        self._graph.add(gtsam.BetweenFactorPose2(a, b, rel, gtsam.noiseModel.Diagonal.Sigmas(sig)))

    def add_odometry(self, a: int, b: int, pa: PlanarPose, pb: PlanarPose, steps: int) -> None:
        """A sequential edge: b's pose relative to a's, as tracked over `steps` frames."""
        k = np.sqrt(max(steps, 1))
        c = self._cfg
        self._between(
            a,
            b,
            pa,
            pb,
            np.array([c.odometry_sigma_m, c.odometry_sigma_m, c.odometry_sigma_rad]) * k,
        )

    def add_loop(self, a: int, b: int, pa: PlanarPose, pb: PlanarPose) -> None:
        """A loop edge: b relative to a as measured by matching b's image against a's."""
        c = self._cfg
        robust = gtsam.noiseModel.Robust.Create(
            gtsam.noiseModel.mEstimator.Cauchy.Create(1.0),
            gtsam.noiseModel.Diagonal.Sigmas(
                np.array([c.loop_sigma_m, c.loop_sigma_m, c.loop_sigma_rad])
            ),
        )
        rel = _pose2(pa).between(_pose2(pb))
        self._graph.add(gtsam.BetweenFactorPose2(a, b, rel, robust))
        self._loops += 1

    def optimize(self) -> dict[int, PlanarPose]:
        """Optimised (x, y, yaw) of every node (pitch 0: callers keep their own)."""
        result = gtsam.LevenbergMarquardtOptimizer(self._graph, self._values).optimize()
        self._values = result
        out = {}
        for key in result.keys():  # noqa: SIM118 - gtsam.Values is not a dict
            p = result.atPose2(key)
            out[int(key)] = PlanarPose(float(p.x()), float(p.y()), float(p.theta()))
        return out
