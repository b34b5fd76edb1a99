"""Our limit stage: the least-squares closest trajectory on the same time grid that meets
the velocity and acceleration limits, one banded QP per joint (interior point, finished
by an exact active-set solve)."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import LinAlgError

from percussion_gym.errors import KinematicsError, PercussionGymError
from percussion_gym.robot.limits.arrays import _as_joints, _as_limit, _as_times, _float_array, _uniform_dt
from percussion_gym.robot.limits.banded import (  # noqa: F401  (_ggt_block: its cache, for tests)
    _BAND,
    _band_cholesky,
    _band_solve,
    _braking_path,
    _g_rows,
    _ggt_block,
    _gt_rows,
    _row_noise,
    _shrink_into_limits,
    _shrink_towards,
)
from percussion_gym.robot.ur3 import (
    DEFAULT_MAX_JOINT_ACCEL_RAD_S2,
    MAX_JOINT_SPEED_RAD_S,
)

QP_MAX_ITERATIONS = 200  # interior-point iterations before giving up on the exact finish
QP_FEASIBILITY_RTOL = 1e-12  # largest violation of a constraint accepted, relative to its limit
_CROSSOVER_MU_RTOL = 1e-9  # try the exact finish once complementarity fell by this factor
_IPM_MU_RTOL = 1e-15  # the interior point alone stops at this complementarity (relative)
_STEP_FRACTION = 0.995  # fraction of the step to the boundary taken
_MAX_WEIGHT = 1e250  # barrier weights λ/s are capped here (no overflow; far beyond any effect)
_PRIMAL_GUESS_TOLERANCES = (1e-6, 1e-4)  # last resort: active set = rows within this of their limit
_WARM_PIVOTS = 3  # active-set iterations allowed to a guess before the interior point
_WARM_MAX_RATIO = 2.0  # ... and only when no reference row exceeds its limit by more than this factor
_WARM_MARGIN = 1e-6  # strict complementarity (relative) a warm-started optimum must show


# --------------------------------------------------------------------------- the QP (ours)


@dataclass
class QPInfo:
    """How :func:`enforce_limits_qp` solved each joint (arrays are per joint).

    ``exact[j]``: the returned joint trajectory is the QP optimum, verified by the KKT
    conditions on its active set (to rounding); otherwise it is the interior-point
    iterate (degenerate optima), within ``error_bound_rad[j]`` of the optimum in the
    2-norm over samples (certified: for this 1-strongly convex problem and a feasible q,
    ‖q − q*‖² ≤ 2·(primal − dual objective) = ‖r_d‖² + 2 λᵀs; the bound is loose — on
    fuzzed degenerate cases the iterate was within 5e-8 rad of SLSQP's optimum). ``n_active``: rows at a
    limit; ``max_violation_rel``: the largest ratio − 1 over all rows of the returned
    trajectory (≤ 0: every limit met); ``iterations``: interior-point iterations.
    """

    iterations: int
    exact: np.ndarray
    n_active: np.ndarray
    error_bound_rad: np.ndarray
    max_violation_rel: np.ndarray
    dt_s: float
    notes: list[str] = field(default_factory=list)


class _BandedQP:
    """min ½‖y − r‖² s.t. −1 ≤ G0 p ≤ 1 per joint, p = [prefix, y].

    ``G0`` stacks the first differences (÷ v·dt) and second differences (÷ a·dt²) of the
    padded vector ``p`` (length P = k + n), interleaved by position so that ``G0 G0ᵀ``
    is banded (bandwidth 4). All joints are solved together: arrays are (J, ·) and the
    Newton systems of all joints form one block-diagonal banded matrix.
    """

    def __init__(self, r: np.ndarray, prefix: np.ndarray, c1: np.ndarray, c2: np.ndarray, moving: bool = False,
                 warm: bool = True):
        self.r = r  # (J, n)
        self.warm = bool(warm)  # try guessed active sets before the interior point (same optimum)
        self.prefix = prefix  # (J, k)
        self.J, self.n = r.shape
        self.k = prefix.shape[1]
        self.P = self.n + self.k
        self.mm = 2 * self.P - 3
        self.scale = np.empty((self.J, self.mm))
        self.scale[:, 0::2] = c1[:, None]
        self.scale[:, 1::2] = c2[:, None]
        # a moving prefix (J, 2): its own step (row 0) is fixed and constrains nothing; it is
        # rescaled to sit at half its limit so that the interior point keeps a positive slack
        self.moving = bool(moving)
        if self.moving:
            self.scale[:, 0] = np.maximum(c1, 2.0 * np.abs(prefix[:, 1] - prefix[:, 0]))
            self.brake = _braking_path(prefix, self.n, c2)
        self.ggt = self._ggt_band()

    def full(self, y: np.ndarray) -> np.ndarray:
        return np.concatenate([self.prefix, y], axis=1) if self.k else y

    def g(self, p: np.ndarray) -> np.ndarray:
        return _g_rows(p, self.scale)

    def g_dir(self, dy: np.ndarray) -> np.ndarray:
        """G0 applied to a direction (zero on the fixed prefix)."""
        if self.k:
            dy = np.concatenate([np.zeros((self.J, self.k)), dy], axis=1)
        return self.g(dy)

    def gt(self, lam: np.ndarray) -> np.ndarray:
        return _gt_rows(lam, self.scale, self.k)

    def g_joint(self, j: int, y: np.ndarray) -> np.ndarray:
        p = np.concatenate([self.prefix[j], y]) if self.k else y
        return _g_rows(p, self.scale[j])

    def _ggt_band(self) -> np.ndarray:
        """Lower band storage (5, J·mm) of the block-diagonal G0 G0ᵀ (variables only):
        ``ab[d, i] = M[i + d, i]``, zero across joint blocks. Each joint's block depends
        only on (n, k) and its limits: cached (:func:`_ggt_block`, the same numbers)."""
        ab = np.empty((_BAND + 1, self.J * self.mm))
        for j in range(self.J):
            # rows that touch only the fixed prefix (row 0 when k ≥ 2) do not enter G
            s0 = float(self.scale[j, 0]) if self.k < 2 else float(self.scale[j, 2])
            ab[:, j * self.mm : (j + 1) * self.mm] = _ggt_block(self.n, self.k, s0, float(self.scale[j, 2]),
                                                                float(self.scale[j, 1]))
        return ab

    def strictly_feasible_start(self) -> np.ndarray:
        """The reference shrunk about its first sample (or the start pose) until every
        scaled constraint is at most 0.9 in magnitude: strictly inside the limits."""
        if self.moving:  # the braking path plus a fraction of the reference's own motion
            gb = np.abs(self.g(self.full(self.brake))).max(axis=1, keepdims=True)
            motion = self.r - self.r[:, :1]
            worst = np.abs(self.g_dir(motion)).max(axis=1, keepdims=True)
            theta = np.minimum(0.99, 0.9 * (1.0 - gb) / np.maximum(worst, 1e-300))
            return self.brake + theta * motion
        if self.k:
            p_ref = np.concatenate([self.r[:, :1], self.r[:, :1], self.r], axis=1)  # at rest before sample 1
            base = self.prefix[:, :1]
        else:
            p_ref = self.r
            base = self.r[:, :1]
        worst = np.abs(self.g(p_ref)).max(axis=1, keepdims=True)
        theta = np.minimum(0.99, 0.9 / np.maximum(worst, 1e-300))
        p0 = base + theta * (p_ref - p_ref[:, :1])
        return p0[:, self.k :] if self.k else p0

    # ------------------------------------------------------------------ exact finish
    def equality_solve(self, j: int, sign: np.ndarray):
        """Minimise ½‖y − r‖² with the rows where ``sign`` ≠ 0 held at their limit
        (``sign_i · (G0 p)_i = 1``): ``y = r − G_Aᵀν`` with ``(G_A G_Aᵀ) ν = G_A r − b``,
        a banded Cholesky (the active rows' principal submatrix of the banded G0 G0ᵀ),
        plus two steps of iterative refinement. Returns ``(y, rows, ν)`` or None if
        ``G_A G_Aᵀ`` is numerically singular (linearly dependent active rows)."""
        ii = np.flatnonzero(sign)
        if ii.size == 0:
            return self.r[j].copy(), ii, np.zeros(0)
        sg = sign[ii]
        band = self.ggt[:, j * self.mm : (j + 1) * self.mm]
        na = ii.size
        ab = np.zeros((_BAND + 1, na))
        ab[0] = band[0, ii]
        for d in range(1, min(_BAND, na - 1) + 1):
            gap = ii[d:] - ii[:-d]
            near = gap <= _BAND
            vals = np.zeros(na - d)
            vals[near] = band[gap[near], ii[:-d][near]] * sg[d:][near] * sg[:-d][near]
            ab[d, : na - d] = vals
        steps = 3  # solve, then refine twice on the constraint residual
        try:
            factor = _band_cholesky(ab)
        except LinAlgError:
            # dependent active rows (degenerate vertex, more active rows than the motion
            # has freedom): the system is singular but consistent. Iterated Tikhonov — the
            # ridged factor with refinement on the residual — converges to a solution.
            ab[0] += 1e-12 * ab[0].max()
            steps = 12
            try:
                factor = _band_cholesky(ab)
            except LinAlgError:  # pragma: no cover - ridged matrix is positive definite
                return None
        lam = np.zeros(self.mm)
        y = self.r[j]
        nu = np.zeros(na)
        noise = self.row_noise(j, self.r[j])[ii]
        for step in range(steps):
            residual = sg * self.g_joint(j, y)[ii] - 1.0
            if step > 0 and np.all(np.abs(residual) <= noise):
                break
            nu = nu + _band_solve(factor, residual)
            lam[ii] = sg * nu
            y = self.r[j] - _gt_rows(lam, self.scale[j], self.k)
        if not (np.all(np.isfinite(y)) and np.all(np.isfinite(nu))):
            return None
        return y, ii, nu

    def row_noise(self, j: int, y: np.ndarray) -> np.ndarray:
        big = max(np.abs(y).max(), np.abs(self.prefix[j]).max() if self.k else 0.0)
        return _row_noise(big, self.scale[j])

    def active_set_finish(self, j: int, sign: np.ndarray, max_iter: int = 25):
        """Primal–dual active-set (block pivoting) iterations from a guessed active set:
        solve the equality problem, then keep the rows with ν ≥ 0 and add the violated
        rows, until the set repeats. It stops only when the KKT conditions hold — every
        ν ≥ −1e-12·max ν and every row within its limit to rounding (:meth:`row_noise`)
        — which for this strictly convex QP identifies the unique optimum.
        Returns (y or None, n_active)."""
        y, n_act, _ = self._pivot(j, sign, max_iter)
        return y, n_act

    def _pivot(self, j: int, sign: np.ndarray, max_iter: int):
        """:meth:`active_set_finish`, also returning ``(sign, ν, rows)`` of the verified
        active set (None when not verified)."""
        n_act = int(np.count_nonzero(sign))
        changes = []  # rows changed per iteration: a guess that is not close diverges
        for _ in range(max_iter):
            solved = self.equality_solve(j, sign)
            if solved is None:
                return None, n_act, None
            y, ii, nu = solved
            n_act = int(ii.size)
            g = self.g_joint(j, y)
            tol = self.row_noise(j, y)
            tol_nu = 1e-12 * (np.abs(nu).max() if nu.size else 0.0)
            new = np.zeros_like(sign)
            keep = nu >= -tol_nu
            new[ii[keep]] = sign[ii[keep]]
            new[g > 1.0 + tol] = 1.0
            new[g < -1.0 - tol] = -1.0
            if np.array_equal(new, sign):
                return y, n_act, (sign, nu, g)
            changes.append(int(np.count_nonzero(new != sign)))
            if len(changes) >= 3 and changes[-1] >= changes[-2] >= changes[-3]:
                return None, n_act, None
            sign = new
        return None, n_act, None

    def warm_finish(self, j: int, guesses, max_iter: int = _WARM_PIVOTS):
        """The exact optimum of joint ``j`` from guessed active sets (sign vectors), before
        any interior-point iteration, or None. Accepted only when :meth:`_pivot` verifies
        it *and* it is strictly complementary by a wide margin — every active row's
        ν > ``_WARM_MARGIN``·max ν and every other row within 1 − ``_WARM_MARGIN`` of its
        limit: such an optimum has one active set only (the rows' values and multipliers
        are unique and far from the thresholds), so the interior point's finish reaches
        the same set, and the same numbers (:meth:`equality_solve` depends on the set
        alone). Degenerate or near-degenerate optima are left to the interior point.
        Returns (y, n_active) or None."""
        for sign in guesses:
            y, n_act, kkt = self._pivot(j, sign, max_iter)
            if y is None:
                continue
            final, nu, g = kkt
            act = final != 0
            if nu.size and not nu.min() > _WARM_MARGIN * nu.max():
                continue
            if np.any(~act) and not np.abs(g[~act]).max() < 1.0 - _WARM_MARGIN:
                continue
            return y, n_act
        return None

    def repair(self, j: int, y: np.ndarray) -> np.ndarray:
        """:func:`_shrink_into_limits` on this joint (about the start pose or the mean;
        towards the braking path after a moving start)."""
        if self.moving:
            base = np.concatenate([self.prefix[j], self.brake[j]])
            return _shrink_towards(np.concatenate([self.prefix[j], y]), base, self.scale[j])[self.k :]
        if self.k:
            p = _shrink_into_limits(np.concatenate([self.prefix[j], y]), self.scale[j], float(self.prefix[j, 0]))
            return p[self.k :]
        return _shrink_into_limits(y, self.scale[j], float(np.mean(y)))

    # ------------------------------------------------------------------ interior point
    def newton_factor(self, w_inv: np.ndarray):
        """Banded Cholesky of G0 G0ᵀ + diag(W⁻¹) (the constraint-space normal matrix).
        Unlike I + G0ᵀ W G0 it stays well conditioned as W → ∞ on active rows (W⁻¹ → 0
        there; huge W⁻¹ on inactive rows only decouples them, and Cholesky is
        insensitive to diagonal scaling)."""
        ab = self.ggt.copy()
        ab[0] += w_inv.ravel()
        try:
            return _band_cholesky(ab)
        except LinAlgError:
            pass
        # Degenerate optimum (dependent active rows: G_A G_Aᵀ singular while W⁻¹ → 0 on
        # them): a small dual regularisation W⁻¹ + δ, per joint block, keeps the step
        # defined; it only damps the multiplier change along the dependent directions.
        diag = ab[0].reshape(self.J, self.mm)
        ridge = 1e-13 * diag.max(axis=1, keepdims=True)
        for _ in range(6):
            trial = ab.copy()
            trial[0] = (diag + ridge).ravel()
            try:
                return _band_cholesky(trial)
            except LinAlgError:
                ridge *= 100.0
        return _band_cholesky(trial)  # raises: handled by the caller

    def direction(self, factor, r_d, w_p, w_m, w_inv, r_pp, rho, e):
        """Newton step of the primal–dual system with independent slacks.

        With W = W⁺ + W⁻ (W± = λ±/s±), e = r_c⁺/s⁺ − r_c⁻/s⁻, the primal residual
        r_p⁺ = G0 p + s⁺ − 1 and ρ = s⁺ + s⁻ − 2 (= r_p⁺ + r_p⁻):
        (G0 G0ᵀ + W⁻¹) δ = −G0 r_d − W⁻¹ e + (W⁺/W) r_p⁺ − (W⁻/W) r_p⁻,  dy = −r_d − G0ᵀ δ,
        then the slack and multiplier steps in forms without cancellation of the large
        weights (each term is bounded by the step sizes)."""
        r_pm = rho - r_pp
        rhs = -self.g_dir(r_d) - w_inv * e + (w_p * w_inv) * r_pp - (w_m * w_inv) * r_pm
        delta = _band_solve(factor, rhs.ravel()).reshape(self.J, self.mm)
        dy = -r_d - self.gt(delta)
        base = delta + e
        ds_p = -w_inv * (base + w_m * rho)
        ds_m = w_inv * (base - w_p * rho)
        return dy, ds_p, ds_m

    def solve(self) -> tuple[np.ndarray, QPInfo]:
        J = self.J
        r = self.r
        done = np.zeros(J, dtype=bool)  # exact optimum found (KKT verified)
        result = self.strictly_feasible_start()
        n_active = np.zeros(J, dtype=np.int64)
        notes: list[str] = []
        # a reference already within its limits is its own optimum
        g_ref = self.g(self.full(r))
        inside = np.abs(g_ref).max(axis=1) <= 1.0
        result[inside] = r[inside]
        done |= inside
        y = result.copy()
        g = self.g(self.full(y))
        s_p, s_m = 1.0 - g, 1.0 + g
        lam0 = (np.abs(r - y).max(axis=1, keepdims=True) + 1e-3 * self.scale[:, 1:2]) * self.scale
        lam_p = lam0 / s_p * np.mean(s_p, axis=1, keepdims=True)
        lam_m = lam0 / s_m * np.mean(s_m, axis=1, keepdims=True)
        m = 2 * self.mm
        mu0 = (np.sum(s_p * lam_p, axis=1) + np.sum(s_m * lam_m, axis=1)) / m
        stopped = np.zeros(J, dtype=bool)  # interior point converged (or stalled) without a verified finish
        last_try = np.full(J, np.inf)
        mu_hist = np.full((J, 10), np.inf)  # progress measure of the last ten iterations
        r_scale = 1.0 + np.abs(r).max(axis=1)
        it = 0
        ratio_ref = np.abs(g_ref).max(axis=1)
        if self.warm and np.all(ratio_ref[~done] <= _WARM_MAX_RATIO):
            # warm start: the active sets guessed at the interior point's start (s < λ) and
            # the rows the reference violates, finished exactly when unambiguous; only for
            # references a little over their limits (far over, e.g. a join's jump, the
            # guesses rarely converge and the interior point runs anyway)
            for j in np.flatnonzero(~done):
                guesses = [(s_p[j] < lam_p[j]).astype(np.float64) - (s_m[j] < lam_m[j]),
                           np.where(np.abs(g_ref[j]) > 1.0, np.sign(g_ref[j]), 0.0)]
                found = self.warm_finish(j, guesses)
                if found is not None:
                    result[j], n_active[j] = found
                    done[j] = True

        def try_finish(joints, max_iter=8, primal_guesses=()):
            for j in joints:
                guesses = [(s_p[j] < lam_p[j]).astype(np.float64) - (s_m[j] < lam_m[j])]
                gj = self.g_joint(j, y[j])
                guesses += [np.where(np.abs(gj) > 1.0 - tau, np.sign(gj), 0.0) for tau in primal_guesses]
                for sign in guesses:
                    y_exact, n_active[j] = self.active_set_finish(j, sign, max_iter)
                    if y_exact is not None:
                        result[j] = y_exact
                        done[j] = True
                        break

        for it in range(1, QP_MAX_ITERATIONS + 1):
            active = ~(done | stopped)
            if not active.any():
                break
            mu = (np.sum(s_p * lam_p, axis=1) + np.sum(s_m * lam_m, axis=1)) / m
            want = active & (mu <= _CROSSOVER_MU_RTOL * mu0) & (mu < 1e-3 * last_try)
            if want.any():
                idx = np.flatnonzero(want)
                last_try[idx] = mu[idx]
                try_finish(idx)
                active &= ~done
            g = self.g(self.full(y))
            r_d = (y - r) + self.gt(lam_p - lam_m)
            r_pp = g + s_p - 1.0
            rho = s_p + s_m - 2.0
            # progress measure: complementarity and both residuals, relative
            phi = mu / mu0 + np.abs(r_d).max(axis=1) / r_scale + np.abs(r_pp).max(axis=1) + np.abs(rho).max(axis=1)
            # stalled: no halving in three iterations once small, or (late) no tenfold drop in ten
            stall = (phi <= _CROSSOVER_MU_RTOL) & (phi > 0.5 * mu_hist[:, -3])
            if it > 40:
                stall |= phi > 0.1 * mu_hist[:, 0]
            mu_hist = np.concatenate([mu_hist[:, 1:], phi[:, None]], axis=1)
            conv = active & ((phi <= _IPM_MU_RTOL) | stall)
            stopped |= conv
            active &= ~conv
            if not active.any():
                break
            with np.errstate(over="ignore"):
                w_p, w_m = lam_p / s_p, lam_m / s_m
            w_p, w_m = np.minimum(w_p, _MAX_WEIGHT), np.minimum(w_m, _MAX_WEIGHT)
            w_inv = 1.0 / (w_p + w_m)
            try:
                factor = self.newton_factor(w_inv)
            except LinAlgError:  # pragma: no cover - positive definite by construction
                notes.append(f"iteration {it}: Newton matrix not positive definite; stopped")
                break
            # predictor (affine scaling): r_c = s·λ
            dy, ds_p, ds_m = self.direction(factor, r_d, w_p, w_m, w_inv, r_pp, rho, lam_p - lam_m)
            dl_p, dl_m = -lam_p - w_p * ds_p, -lam_m - w_m * ds_m
            longest = np.minimum(self._max_step(s_p, ds_p, s_m, ds_m), self._max_step(lam_p, dl_p, lam_m, dl_m))
            a = np.minimum(1.0, longest)[:, None]
            mu_aff = (np.sum((s_p + a * ds_p) * (lam_p + a * dl_p), axis=1)
                      + np.sum((s_m + a * ds_m) * (lam_m + a * dl_m), axis=1)) / m
            sigma = np.minimum(1.0, mu_aff / np.maximum(mu, 1e-300)) ** 3
            # corrector (Mehrotra)
            rc_p = s_p * lam_p + ds_p * dl_p - (sigma * mu)[:, None]
            rc_m = s_m * lam_m + ds_m * dl_m - (sigma * mu)[:, None]
            e_p, e_m = rc_p / s_p, rc_m / s_m
            dy, ds_p, ds_m = self.direction(factor, r_d, w_p, w_m, w_inv, r_pp, rho, e_p - e_m)
            dl_p, dl_m = -e_p - w_p * ds_p, -e_m - w_m * ds_m
            longest = np.minimum(self._max_step(s_p, ds_p, s_m, ds_m), self._max_step(lam_p, dl_p, lam_m, dl_m))
            alpha = np.minimum(1.0, _STEP_FRACTION * longest)
            alpha[~active] = 0.0
            a = alpha[:, None]
            new = (y + a * dy, s_p + a * ds_p, s_m + a * ds_m, lam_p + a * dl_p, lam_m + a * dl_m)
            # a joint whose step broke down numerically (degenerate limits, overflow) keeps
            # its last iterate and stops
            broken = ~np.all([np.all(np.isfinite(z), axis=1) for z in new], axis=0)
            broken |= ~np.all([np.all(z > 0, axis=1) for z in new[1:]], axis=0)
            if broken.any():
                for z_new, z_old in zip(new, (y, s_p, s_m, lam_p, lam_m)):
                    z_new[broken] = z_old[broken]
                stopped |= broken & active
            y, s_p, s_m, lam_p, lam_m = new
        else:
            notes.append(f"interior point stopped after {QP_MAX_ITERATIONS} iterations")
        left = np.flatnonzero(~done)
        result[left] = y[left]
        try_finish(left, 15, _PRIMAL_GUESS_TOLERANCES)
        for j in np.flatnonzero(~done):
            notes.append(f"joint {j}: active-set finish not verified; interior-point iterate returned")
        for j in range(J):
            result[j] = self.repair(j, result[j])
        # certificate for the joints left with the interior iterate (now feasible after the
        # repair): ‖y − y*‖² ≤ 2 (f(y) − dual(λ)) = ‖r_d‖² + 2 λᵀs, with r_d and s of y itself
        g = self.g(self.full(result))
        r_d = (result - r) + self.gt(lam_p - lam_m)
        gap = np.sum(r_d**2, axis=1) + 2.0 * (np.sum((1.0 - g) * lam_p, axis=1) + np.sum((1.0 + g) * lam_m, axis=1))
        info = QPInfo(
            iterations=it,
            exact=done.copy(),
            n_active=n_active,
            error_bound_rad=np.where(done, 0.0, np.sqrt(np.maximum(gap, 0.0))),
            max_violation_rel=np.zeros(J),
            dt_s=float("nan"),
            notes=notes,
        )
        return result, info

    @staticmethod
    def _max_step(a_p, da_p, a_m, da_m) -> np.ndarray:
        """Largest α ≤ ∞ keeping a + α·da ≥ 0 (both halves), per joint."""
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            ratio_p = np.where(da_p < 0, a_p / -da_p, np.inf)
            ratio_m = np.where(da_m < 0, a_m / -da_m, np.inf)
        return np.minimum(ratio_p.min(axis=1), ratio_m.min(axis=1))


def enforce_limits_qp(
    t_s,
    q_ref,
    v_max=MAX_JOINT_SPEED_RAD_S,
    a_max=DEFAULT_MAX_JOINT_ACCEL_RAD_S2,
    *,
    q_start=None,
    qd_start=None,
    return_info: bool = False,
    warm_start: bool = True,
):
    """Joint trajectory closest to ``q_ref`` (least squares) that meets the velocity and
    acceleration limits *at the original times* (ours; the paper removes waypoints).

    Per joint ``j``, with ``dt`` the (uniform) time step::

        minimise   Σ_k (x_k − r_k)²
        subject to |x_{k+1} − x_k| ≤ v_max_j·dt           (k = 0 … N−2)
                   |x_{k+1} − 2x_k + x_{k−1}| ≤ a_max_j·dt²  (k = 1 … N−2)

    ``q_start`` (J,) optionally fixes the start: ``x_0 = q_start`` with the robot at rest
    there before ``t_s[0]`` (a virtual ``x_{−1} = q_start``, so also
    ``|x_1 − q_start| ≤ a_max·dt²``). Every such start is reachable (staying at rest is
    feasible), so only a malformed ``q_start`` is an error.

    ``qd_start`` (J,) rad/s, with ``q_start``: the robot is moving there instead, its
    last step before ``t_s[0]`` being ``qd_start·dt`` (a virtual ``x_{−1} = q_start −
    qd_start·dt``): the first output steps meet the acceleration limit across that step, so
    that a stretch re-solved from a point of a trajectory already played joins it within
    the limits (the refinement env's windows). Every such start with
    ``|qd_start| ≤ v_max`` is feasible (braking at the acceleration limit); a faster one
    is a :class:`KinematicsError`.

    Time grid: ``t_s`` must be uniform to ``UNIFORM_DT_RTOL`` (1e-6 relative; arange or
    linspace rounding passes); otherwise a :class:`KinematicsError` asks to resample
    (:func:`resample_trajectory`) — resampling here would silently change the output grid.

    Method (exact, O(N) per iteration, all joints at once):

    1. *Interior point.* Mehrotra predictor–corrector primal–dual method with the rows
       scaled to ``−1 ≤ G0 p ≤ 1`` and interleaved by position. Its Newton systems are
       solved in constraint space, ``(G0 G0ᵀ + W⁻¹) δ = …`` (W = λ/s): ``G0 G0ᵀ`` is
       banded (bandwidth 4) and constant, so each iteration is one LAPACK banded
       Cholesky (``dpbtrf``) of the block-diagonal band of all joints. Unlike the primal
       form ``I + G0ᵀ W G0``, this matrix stays well conditioned as the active rows'
       weights W → ∞ (W⁻¹ → 0 there; a huge W⁻¹ on an inactive row only decouples it).
       Typically 15–25 iterations, from a strictly feasible start (the reference shrunk
       towards its first sample); a reference already within its limits is returned
       as is (it is its own optimum).
    2. *Exact finish.* Once complementarity is small the active set is read off
       (``s < λ``) and the equality-constrained least-squares problem on it is solved
       directly: ``x = r − Aᵀν``, ``(A Aᵀ) ν = A r − b``, a banded Cholesky of the active
       rows' submatrix of ``G0 G0ᵀ`` with iterative refinement. Primal–dual active-set
       (block-pivoting) iterations then drop rows with ν < 0 and add violated rows until
       the set repeats; the result is accepted only when the KKT conditions of this
       strictly convex QP hold — every ν ≥ 0 (to 1e-12 of the largest) and every row
       within its limit to rounding — so it *is* the optimum, to floating-point rounding.
       Degenerate optima (dependent active rows, e.g. white noise hundreds of times over
       the limits on a short trajectory) may fail the check; the joint then keeps the
       interior-point iterate (``QPInfo.exact`` False, with a certified distance bound).
    Warm start (``warm_start``, default on; the same numbers either way): when no row of
    the reference exceeds its limit more than twofold, step 2 is tried first from two
    guessed active sets — the rows the reference violates, and the rows near their limit
    at the interior point's start — with at most three active-set iterations. A result
    is kept only when verified as in step 2 *and* strictly complementary by a margin
    (every active ν > 1e-6·max ν, every other row within 1 − 1e-6 of its limit): its
    active set is then the only one, the interior point's finish would reach the same
    set, and the equality solve, a function of the set alone, gives the same numbers.
    Other joints (and all joints when one reference is far over) take steps 1–2.
    ``QPInfo.iterations`` is then 1 when no joint needed the interior point.
    3. *Feasibility repair* (proof): if any computed row still exceeds its limit by
       rounding, the joint's motion is shrunk about a constant trajectory (the start
       pose, else the mean) by the largest ratio ρ: the constant meets every row with
       zero and the rows are linear in q, so every ratio becomes (old ratio)/ρ ≤ 1; the
       move is (1 − 1/ρ)·|q − constant|, rounding-sized. It runs on the returned numbers
       themselves, so the guarantee holds for the caller's ``np.diff``: every
       ``|Δq|/(v·dt)`` and ``|Δ²q|/(a·dt²)`` is ≤ 1 (checked before returning; at worst
       1 + ``QP_FEASIBILITY_RTOL``, else an internal error is raised).

    Measured (one core): 6000 samples × 6 joints of a 3 Hz shake over the limits in
    ≈ 0.4–0.6 s; see ``scripts/benchmarks/bench_limits.py``.

    Returns ``q`` (N, J) on the same times, or ``(q, info)`` with ``return_info``.
    """
    t = _as_times(t_s, min_samples=3)
    x = _as_joints(q_ref, t.size, "q_ref")
    n_j = x.shape[1]
    v = _as_limit(v_max, n_j, "v_max", "rad/s")
    a = _as_limit(a_max, n_j, "a_max", "rad/s²")
    dt = _uniform_dt(t)
    if q_start is not None:
        qs = _float_array(q_start, "q_start")
        if qs.shape != (n_j,):
            raise KinematicsError(f"q_start must have one angle per joint, shape ({n_j},), got {qs.shape}")
        bad = np.flatnonzero(~np.isfinite(qs))
        if bad.size:
            raise KinematicsError(f"q_start[{bad[0]}] is {qs[bad[0]]}: joint angles must be finite")
        prefix = np.stack([qs, qs], axis=1)
        if qd_start is not None:
            qd = _float_array(qd_start, "qd_start")
            if qd.shape != (n_j,) or not np.all(np.isfinite(qd)):
                raise KinematicsError(f"qd_start must be one finite speed per joint, shape ({n_j},) (rad/s), got {qd!r}")
            fast = np.flatnonzero(np.abs(qd) > v * (1.0 + QP_FEASIBILITY_RTOL))
            if fast.size:
                j = int(fast[0])
                raise KinematicsError(f"qd_start[{j}] is {qd[j]!r} rad/s, beyond joint {j}'s speed limit {v[j]!r} rad/s")
            prefix[:, 0] = qs - qd * dt
        r = x[1:].T.copy()
    else:
        prefix = np.zeros((n_j, 0))
        r = x.T.copy()
    c1, c2 = v * dt, a * dt * dt
    if not (np.all(c2 > 0) and np.all(np.isfinite(c2))):
        raise KinematicsError(f"a_max·dt² underflows or overflows for dt = {dt!r} s: rescale the time axis")
    # offsets about the first reference sample keep the numbers small (the QP is shift-invariant)
    offset = x[0][:, None]
    if qd_start is not None and q_start is None:
        raise KinematicsError("qd_start needs q_start (the start pose it moves from)")
    moving = qd_start is not None and bool(np.any(prefix[:, 0] != prefix[:, 1]))
    qp = _BandedQP(r - offset, prefix - offset, c1, c2, moving=moving, warm=warm_start)
    y, info = qp.solve()
    out = np.empty_like(x)
    if q_start is not None:
        out[0] = q_start
        out[1:] = (y + offset).T
    else:
        out[:] = (y + offset).T
    # the offset's rounding can tip a row at its limit over by an ulp: repair again in the
    # caller's units, and count the move in the certificate
    scale = qp.scale
    viol = np.empty(n_j)
    for j in range(n_j):
        p = np.concatenate([prefix[j], out[1:, j]]) if q_start is not None else out[:, j].copy()
        if moving:
            fixed = _shrink_towards(p, np.concatenate([prefix[j], qp.brake[j] + offset[j]]), scale[j])
        else:
            centre = float(qs[j]) if q_start is not None else float(np.mean(p))
            fixed = _shrink_into_limits(p, scale[j], centre)
        moved = float(np.abs(fixed - p).max())
        if moved > 0.0:
            out[:, j] = np.concatenate([[qs[j]], fixed[2:]]) if q_start is not None else fixed
            info.error_bound_rad[j] += moved * np.sqrt(p.size)
        viol[j] = np.abs(_g_rows(fixed, scale[j])).max() - 1.0
    info.max_violation_rel = viol
    info.dt_s = dt
    if viol.max() > QP_FEASIBILITY_RTOL:  # pragma: no cover - would be a bug
        j = int(np.argmax(viol))
        raise PercussionGymError(f"internal error: joint {j} misses its limits by {viol[j]:.3g} (relative) after the QP")
    return (out, info) if return_info else out
