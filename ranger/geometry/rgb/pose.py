"""Robust planar pose from matches with a keyframe: 3 DOF (x, y, yaw), pitch and height known.

Each match contributes a reprojection residual when the keyframe knows its depth, else an
epipolar (Sampson) residual when the motion has a baseline, else a rotation-only residual
(the point taken at infinity; a turn in place moves the camera a few millimetres). The
commanded motion enters as a Gaussian prior, so vision corrects the motion prior and the
prior fills in what the images cannot tell (e.g. the length of a step seen only by points
without depth). Gauss-Newton with Cauchy weights; a few starting points are tried and the
lowest robust cost wins, which is how a blocked move (start: no motion) beats the prior.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ranger.geometry.rgb.planar import PlanarPose, wrap


@dataclass(frozen=True)
class PoseSolverConfig:
    """sigma_px: match noise (tracking-resolution pixels); cauchy: robust scale in sigmas;
    inlier_sigmas: a match is an inlier below this many sigmas; min_baseline_m: below this
    predicted baseline points without depth are treated as at infinity; depth_scale_sigma:
    prior on a common scale error of the keyframe's depths (log scale), estimated with the
    pose, so that a keyframe with shallow depth does not shorten every step tracked against
    it (errors in scale would otherwise compound from keyframe to keyframe)."""

    sigma_px: float = 1.5
    sigma_inf_px: float = 3.0
    sigma_epipolar_px: float = 3.0
    sigma_floor_px: float = 2.0
    tukey: float = 3.0
    cauchy: float = 2.5  # robust scale; floor-hypothesis matches use Tukey's with `tukey`
    inlier_sigmas: float = 3.0
    iterations: int = 10
    min_baseline_m: float = 0.05
    depth_scale_sigma: float = 0.15


@dataclass(frozen=True, eq=False)
class PoseFit:
    """The fitted pose, which matches agree with it, and the robust cost (lower is better)."""

    pose: PlanarPose
    inliers: np.ndarray
    cost: float

    @property
    def inlier_count(self) -> int:
        return int(self.inliers.sum())


@dataclass(frozen=True, eq=False)
class MatchSet:
    """Matches between a reference view (pose T_world_ref, pixel ref_uv with z-depth ref_depth_m,
    NaN when unknown) and the current view (pixel cur_uv); K at the tracking resolution."""

    T_world_ref: np.ndarray
    ref_uv: np.ndarray
    ref_depth_m: np.ndarray
    cur_uv: np.ndarray
    K: np.ndarray
    #: matches whose depth is only the floor hypothesis (the reference ray meets the floor
    #: there): metric, but wrong for anything standing on the floor, which the robust
    #: weights then discount
    floor_hypothesis: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.cur_uv)

    @property
    def on_floor(self) -> np.ndarray:
        """(M,) bool: the floor-hypothesis matches (none when not given)."""
        if self.floor_hypothesis is None:
            return np.zeros(len(self), bool)
        return self.floor_hypothesis


def _project(K: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(M, 2) pixels of camera points (depths clamped to 5 cm: behind stays finite)."""
    z = np.maximum(P[:, 2], 0.05)
    out = np.empty((len(P), 2))
    out[:, 0] = P[:, 0] / z * K[0, 0] + K[0, 2]
    out[:, 1] = P[:, 1] / z * K[1, 1] + K[1, 2]
    return out


class _Residuals:
    def __init__(
        self,
        m: MatchSet,
        camera_height_m: float,
        pitch_rad: float,
        prior: PlanarPose,
        prior_sigma: np.ndarray,
        cfg: PoseSolverConfig,
    ) -> None:
        self.m, self.h, self.pitch, self.cfg = m, camera_height_m, pitch_rad, cfg
        self.prior, self.prior_sigma = prior, prior_sigma
        Kinv = np.linalg.inv(m.K)
        self.x1 = np.c_[m.ref_uv, np.ones(len(m))] @ Kinv.T
        self.x2 = np.c_[m.cur_uv, np.ones(len(m))] @ Kinv.T
        self.known = np.isfinite(m.ref_depth_m)
        self.floor_hyp = m.on_floor[self.known]
        self.P = self.x1[self.known] * m.ref_depth_m[self.known, None]
        self.sigma_known = np.where(self.floor_hyp, cfg.sigma_floor_px, cfg.sigma_px)[:, None]
        self.f = float(m.K[0, 0])
        baseline = np.linalg.norm(
            self._relative(prior)[1]
        )  # how far the prior moves the camera from the reference
        self.epipolar = baseline >= cfg.min_baseline_m

    def _relative(self, pose: PlanarPose) -> tuple[np.ndarray, np.ndarray]:
        T_world_cur = PlanarPose(pose.x_m, pose.y_m, pose.yaw_rad, self.pitch).T_world_cam(self.h)
        T = np.linalg.solve(T_world_cur, self.m.T_world_ref)
        return T[:3, :3], T[:3, 3]

    def point_residuals(self, p: np.ndarray) -> np.ndarray:
        """(M, 2) residuals in sigmas; epipolar matches use the first column only."""
        R, t = self._relative(PlanarPose(p[0], p[1], p[2], self.pitch))
        K, cfg = self.m.K, self.cfg
        out = np.zeros((len(self.m), 2))
        if self.known.any():
            scale = np.where(self.floor_hyp, 1.0, np.exp(p[3]))[:, None]
            uv = _project(K, (self.P * scale) @ R.T + t)
            out[self.known] = (uv - self.m.cur_uv[self.known]) / self.sigma_known
        unk = ~self.known
        if unk.any():
            x1, x2 = self.x1[unk], self.x2[unk]
            if self.epipolar and np.linalg.norm(t) > 1e-6:
                out[unk, 0] = self._sampson(R, t, x1, x2)
            else:
                uv = _project(K, x1 @ R.T)
                out[unk] = (uv - self.m.cur_uv[unk]) / cfg.sigma_inf_px
        return out

    def linearized(self, p: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(point residuals (M, 2), stacked residuals, their Jacobian (2M + 4, 4)) at p.

        Analytic for the matches with a depth and those at infinity; the epipolar rows by
        forward differences of their own residual only."""
        rp = self.point_residuals(p)
        m, cfg = len(self.m), self.cfg
        J = np.zeros((2 * m + 4, 4))
        Jp = J[: 2 * m].reshape(m, 2, 4)  # a view: rows (match, u / v)
        T_wc = PlanarPose(p[0], p[1], p[2], self.pitch).T_world_cam(self.h)
        R_cw = T_wc[:3, :3].T
        R_wr, t_wr = self.m.T_world_ref[:3, :3], self.m.T_world_ref[:3, 3]
        K = self.m.K
        known = self.known
        if known.any():
            scale = np.where(self.floor_hyp, 1.0, np.exp(p[3]))[:, None]
            Xw_rel = (self.P * scale) @ R_wr.T + t_wr - T_wc[:3, 3]  # world, from the camera
            X = Xw_rel @ R_cw.T
            d = np.zeros((len(X), 3, 4))  # dX / dp
            d[:, :, 0] = -R_cw[:, 0]
            d[:, :, 1] = -R_cw[:, 1]
            ez_cross = np.stack([-Xw_rel[:, 1], Xw_rel[:, 0], np.zeros(len(X))], axis=1)
            d[:, :, 2] = -(ez_cross @ R_cw.T)
            d[:, :, 3] = np.where(self.floor_hyp[:, None], 0.0, (self.P * scale) @ (R_cw @ R_wr).T)
            Jp[known] = self._project_jacobian(K, X, d) / self.sigma_known[:, :, None]
        unk = ~self.known
        if unk.any():
            t = R_cw @ (t_wr - T_wc[:3, 3])  # the reference camera seen from this one
            if self.epipolar and np.linalg.norm(t) > 1e-6:
                step = 1e-4
                r0 = rp[unk, 0]
                for k in range(4):
                    q = p.copy()
                    q[k] += step
                    Jp[unk, 0, k] = (self._epipolar_residuals(q, unk) - r0) / step
            else:
                Xw = self.x1[unk] @ R_wr.T  # directions: no translation
                X = Xw @ R_cw.T
                d = np.zeros((len(X), 3, 4))
                ez_cross = np.stack([-Xw[:, 1], Xw[:, 0], np.zeros(len(X))], axis=1)
                d[:, :, 2] = -(ez_cross @ R_cw.T)
                Jp[unk] = self._project_jacobian(K, X, d) / cfg.sigma_inf_px
        c, s_ = np.cos(self.prior.yaw_rad), np.sin(self.prior.yaw_rad)
        sig = self.prior_sigma
        J[2 * m :, :] = [
            [c / sig[0], s_ / sig[0], 0.0, 0.0],
            [-s_ / sig[1], c / sig[1], 0.0, 0.0],
            [0.0, 0.0, 1.0 / sig[2], 0.0],
            [0.0, 0.0, 0.0, 1.0 / cfg.depth_scale_sigma],
        ]
        return rp, np.concatenate([rp.ravel(), self.prior_residuals(p)]), J

    @staticmethod
    def _project_jacobian(K: np.ndarray, X: np.ndarray, dX: np.ndarray) -> np.ndarray:
        """(M, 2, 4) d(pixel) / dp from camera points X (M, 3) and dX / dp (M, 3, 4), with
        _project's depth clamp (no pull in depth below it)."""
        z = np.maximum(X[:, 2], 0.05)
        dz = np.where(X[:, 2] > 0.05, 1.0, 0.0)[:, None] * dX[:, 2, :]
        out = np.empty((len(X), 2, 4))
        out[:, 0, :] = K[0, 0] * (dX[:, 0, :] / z[:, None] - (X[:, 0] / z**2)[:, None] * dz)
        out[:, 1, :] = K[1, 1] * (dX[:, 1, :] / z[:, None] - (X[:, 1] / z**2)[:, None] * dz)
        return out

    def _epipolar_residuals(self, p: np.ndarray, unk: np.ndarray) -> np.ndarray:
        R, t = self._relative(PlanarPose(p[0], p[1], p[2], self.pitch))
        return self._sampson(R, t, self.x1[unk], self.x2[unk])

    def _sampson(self, R: np.ndarray, t: np.ndarray, x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
        tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
        E = tx @ R
        Ex1 = x1 @ E.T
        Etx2 = x2 @ E
        num = (x2 * Ex1).sum(1)
        den = np.sqrt(Ex1[:, 0] ** 2 + Ex1[:, 1] ** 2 + Etx2[:, 0] ** 2 + Etx2[:, 1] ** 2)
        return num / np.maximum(den, 1e-12) * self.f / self.cfg.sigma_epipolar_px

    def prior_residuals(self, p: np.ndarray) -> np.ndarray:
        d = self.prior.delta_to(PlanarPose(p[0], p[1], p[2], self.pitch))
        return np.r_[np.asarray(d) / self.prior_sigma, p[3] / self.cfg.depth_scale_sigma]


def _weights(n2: np.ndarray, hard: np.ndarray, c: float, c_hard: float) -> np.ndarray:
    """IRLS weights: Cauchy, and Tukey's biweight (no pull at all beyond c_hard) for the
    matches whose outliers are one-sided (the floor hypothesis)."""
    w = 1.0 / (1.0 + n2 / (c * c))
    tukey = np.where(n2 < c_hard * c_hard, (1.0 - n2 / (c_hard * c_hard)) ** 2, 0.0)
    return np.where(hard, tukey, w)


def _robust_cost(
    r_pts: np.ndarray, r_prior: np.ndarray, hard: np.ndarray, c: float, c_hard: float
) -> float:
    n2 = (r_pts**2).sum(1)
    cauchy = 0.5 * c * c * np.log1p(n2 / (c * c))
    u = np.minimum(n2 / (c_hard * c_hard), 1.0)
    tukey = c_hard * c_hard / 6.0 * (1.0 - (1.0 - u) ** 3)
    return float(np.where(hard, tukey, cauchy).sum() + 0.5 * (r_prior**2).sum())


def fit_planar_pose(
    matches: MatchSet,
    camera_height_m: float,
    pitch_rad: float,
    prior: PlanarPose,
    prior_sigma: np.ndarray,
    starts: list[PlanarPose],
    config: PoseSolverConfig,
) -> PoseFit:
    """The planar pose of the current camera that best explains the matches and the prior."""
    res = _Residuals(matches, camera_height_m, pitch_rad, prior, prior_sigma, config)
    c = config.cauchy
    hard = matches.on_floor
    best: PoseFit | None = None
    for start in starts:
        p = np.r_[start.vector.astype(np.float64), 0.0]
        for _ in range(config.iterations):
            rp, r0, J = res.linearized(p)
            w_pt = _weights((rp**2).sum(1), hard, c, config.tukey)
            w = np.concatenate([np.repeat(w_pt, 2), np.ones(4)])
            A = J.T @ (J * w[:, None]) + 1e-6 * np.eye(4)
            delta = -np.linalg.solve(A, J.T @ (w * r0))
            # a Gauss-Newton step larger than the prior's reach is a bad linearisation
            delta = np.clip(delta, -0.3, 0.3)
            p = p + delta
            p[2] = wrap(float(p[2]))
            if np.abs(delta[:2]).max() < 1e-4 and abs(delta[2]) < 1e-5:
                break
        rp = res.point_residuals(p)
        cost = _robust_cost(rp, res.prior_residuals(p), hard, c, config.tukey)
        if best is None or cost < best.cost:
            n = np.sqrt((rp**2).sum(1))
            best = PoseFit(
                PlanarPose(float(p[0]), float(p[1]), float(p[2]), pitch_rad),
                n < config.inlier_sigmas,
                cost,
            )
    assert best is not None
    return best
