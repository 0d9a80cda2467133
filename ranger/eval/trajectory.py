"""Trajectory error metrics: absolute trajectory error after a similarity alignment.

The alignment is Umeyama's closed form (least squares rotation, translation and scale of
the estimate onto the reference), as in the evo package; tests check agreement with evo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Alignment:
    """est_aligned = scale * R @ est + t."""

    R: np.ndarray
    t: np.ndarray
    scale: float

    def apply(self, points: np.ndarray) -> np.ndarray:
        return self.scale * points @ self.R.T + self.t


def umeyama(est: np.ndarray, ref: np.ndarray, with_scale: bool = True) -> Alignment:
    """The similarity (or rigid, with_scale=False) transform taking est (N, d) onto ref."""
    if est.shape != ref.shape or est.ndim != 2 or len(est) < 2:
        raise ValueError(
            f"need two (N, d) arrays of the same shape, N >= 2; got {est.shape}, {ref.shape}"
        )
    mu_e, mu_r = est.mean(0), ref.mean(0)
    e, r = est - mu_e, ref - mu_r
    cov = r.T @ e / len(est)
    U, D, Vt = np.linalg.svd(cov)
    S = np.eye(est.shape[1])
    if np.linalg.det(U) * np.linalg.det(Vt) < 0:
        S[-1, -1] = -1.0
    R = U @ S @ Vt
    var_e = (e**2).sum() / len(est)
    scale = float(np.trace(np.diag(D) @ S) / var_e) if with_scale and var_e > 0 else 1.0
    t = mu_r - scale * R @ mu_e
    return Alignment(R, t, scale)


@dataclass(frozen=True)
class TrajectoryError:
    """ate_rmse_m: RMSE of positions after the similarity alignment; scale_error: |1 - s| of
    that alignment (0 for a metric estimate); ate_rigid_rmse_m: RMSE after a rigid
    alignment (what a metric map's user sees); final_error_m: rigid-aligned end-point error."""

    ate_rmse_m: float
    scale_error: float
    ate_rigid_rmse_m: float
    final_error_m: float


def trajectory_error(est_xyz: np.ndarray, ref_xyz: np.ndarray) -> TrajectoryError:
    """Errors of an estimated trajectory against the reference (same frames, meters)."""
    sim = umeyama(est_xyz, ref_xyz, with_scale=True)
    rig = umeyama(est_xyz, ref_xyz, with_scale=False)
    d_sim = np.linalg.norm(sim.apply(est_xyz) - ref_xyz, axis=1)
    d_rig = np.linalg.norm(rig.apply(est_xyz) - ref_xyz, axis=1)
    return TrajectoryError(
        float(np.sqrt((d_sim**2).mean())),
        abs(1.0 - sim.scale),
        float(np.sqrt((d_rig**2).mean())),
        float(d_rig[-1]),
    )
