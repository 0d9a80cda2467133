"""ObjectNav metrics as habitat-lab computes them.

Success: the agent called stop with its geodesic distance to the nearest goal view point
below success_distance_m (0.1 m). SPL = S * l / max(l, p), SoftSPL replaces S by
max(0, 1 - d_end / d_start), DTG is the final geodesic distance to the goal.
All inputs come from the simulator's ground truth, never from the agent's beliefs.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

SUCCESS_DISTANCE_M = 0.1


@dataclass(frozen=True)
class EpisodeMetrics:
    success: float
    spl: float
    soft_spl: float
    dtg_m: float
    path_length_m: float
    steps: int


def episode_metrics(
    called_stop: bool,
    start_distance_m: float,
    final_distance_m: float,
    path_length_m: float,
    steps: int,
    success_distance_m: float = SUCCESS_DISTANCE_M,
) -> EpisodeMetrics:
    """Metrics of one episode from true geodesic distances (meters) and the walked path."""
    if start_distance_m <= 0 or not math.isfinite(start_distance_m):
        raise ValueError(f"start_distance_m must be positive and finite, got {start_distance_m}")
    if path_length_m < 0:
        raise ValueError(f"path_length_m must be >= 0, got {path_length_m}")
    success = 1.0 if called_stop and final_distance_m < success_distance_m else 0.0
    efficiency = start_distance_m / max(start_distance_m, path_length_m)
    soft = (
        max(0.0, 1.0 - final_distance_m / start_distance_m)
        if math.isfinite(final_distance_m)
        else 0.0
    )
    return EpisodeMetrics(
        success, success * efficiency, soft * efficiency, final_distance_m, path_length_m, steps
    )
