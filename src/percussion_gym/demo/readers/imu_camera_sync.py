"""IMU to camera: the IMU's clock against the video's, from the data, at any epoch and on periodic shakes.

``imu_offset_s`` = IMU clock time − video time of the same instant. A shaker's motion is
periodic, so the speed the object turns at repeats every half period (a sinusoidal turn's
speed is the same forwards and back) and the turn itself every period: a correlation of
speeds alone has a row of nearly equal peaks, and picking the highest is a guess. So:

1. **Candidates, over every lag.** The angular speed seen by the camera (the turn between
   consecutive detected frames) and the IMU's (its orientation resampled at the frame
   interval, the same low-pass) are correlated over every lag at which the video lies
   inside the IMU's recording (or, if there is none, at least half inside), by FFT with the
   overlap's own normalisation, so the clocks' epochs do not matter (an IMU counting from
   its power-on, an hour ahead). Every local peak within ``CANDIDATE_RATIO`` of the
   highest is a candidate: on a steady shake that is every half period.
2. **Each candidate judged by the whole rotation.** At a candidate lag the camera's rotations
   must be the IMU's through one constant IMU world and one constant mounting:
   camera <- object = world · imu(t + lag) · mount. Every candidate gets the hand-eye
   estimate of both, at the peak's own sub-frame lag (cheap); the ``MAX_CANDIDATES`` best
   then a least-squares fit on every frame, and the RMS of what is left is the candidate's
   residual. A half period off turns the rotation backwards, which no constant rotation
   undoes unless the motion turns about one axis only; a whole period off shows in the
   non-periodic parts (drifts, start and stop). The best candidate's lag is then refined
   by minimising the residual within one frame interval.
3. **Confidence** = 1 − (best residual / second best)²: near 0 when two lags explain the
   take about equally well (a pure one-axis sinusoid is truly ambiguous), and then the
   reader stops and asks for the offset (``imu_offset_s=``) or a sync tap rather than guess.

**Sync tap** (``sync="tap"``): a sharp tap of the instrument at the start of the take, a
spike in the angular speed that both streams see: hold the instrument still for a moment,
tap it, then play. The first spike of each (above ``TAP_MIN_RAD_S`` and ``TAP_THRESHOLD`` ×
the median speed of the ``TAP_QUIET_S`` before it) gives the offset to within a frame; only
candidates within 1.5 frame intervals of it are judged.

(IMU to camera. The project's four alignments, one module each: motion to motion
(:mod:`percussion_gym.trajectory.motion_alignment`), audio to motion
(:mod:`percussion_gym.audio.audio_offset`), stream to stream
(:mod:`percussion_gym.demo.stream_sync`) and IMU to camera
(:mod:`percussion_gym.demo.readers.imu_camera_sync`).)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares, minimize_scalar
from scipy.signal import correlate
from scipy.spatial.transform import Rotation, Slerp

from percussion_gym.errors import DemonstrationError

CANDIDATE_RATIO = 0.6  # a peak of the speed correlation within this fraction of the highest is a candidate
MAX_PEAKS = 400  # at most this many peaks of the speed correlation are judged (about 1 s of work)
MAX_CANDIDATES = 6  # the peaks with the best hand-eye residual that get the full fit
LOW_CONFIDENCE = 0.5  # below: ask for the offset instead of guessing
TAP_THRESHOLD = 8.0  # a tap: the angular speed above this many times its median over the moment before
TAP_QUIET_S = 0.5  # ... the moment before the tap, when the instrument is held still
TAP_MIN_RAD_S = 2.0  # ... and above this speed
MIN_OVERLAP = 0.5  # a lag counts when this share of the video lies inside the IMU's recording


@dataclass(frozen=True)
class ImuOffset:
    """An estimated clock offset (module docstring)."""

    offset_s: float
    confidence: float
    residual_deg: float  # RMS rotation left at the offset, after the world and mounting fit
    candidates: list  # [(lag_s, residual_deg)], best first
    method: str  # "rotation fit", "sync tap" or "given"
    world: Rotation  # camera <- IMU world
    mount: Rotation  # IMU <- object
    drift_ppm: float = 0.0  # the IMU clock's rate error: IMU time = offset_s + (1 + drift_ppm 1e-6) video time

    def imu_time(self, t_video: np.ndarray) -> np.ndarray:
        """The IMU clock's reading at video times ``t_video``."""
        return self.offset_s + (1.0 + 1e-6 * self.drift_ppm) * np.asarray(t_video, dtype=float)

    def report(self) -> dict:
        return {"offset_s": self.offset_s, "drift_ppm": self.drift_ppm, "offset_confidence": self.confidence,
                "residual_deg": self.residual_deg, "method": self.method,
                "candidates": [{"offset_s": lag, "residual_deg": r} for lag, r in self.candidates[:5]]}


def _speed(t: np.ndarray, rotation: Rotation) -> np.ndarray:
    """Angular speed (rad/s) between consecutive samples."""
    return (rotation[:-1].inv() * rotation[1:]).magnitude() / np.diff(t)


def _masked_ncc(x: np.ndarray, wx: np.ndarray, y: np.ndarray, wy: np.ndarray, min_pairs: int) -> np.ndarray:
    """Normalised cross-correlation of x against y at every shift j (pairs x[k], y[k + j]),
    each shift normalised over the samples both masks keep there (NaN with fewer than
    ``min_pairs``); index j + len(x) - 1."""
    wx, wy = np.asarray(wx, float), np.asarray(wy, float)
    x, y = np.where(wx > 0, x, 0.0), np.where(wy > 0, y, 0.0)

    def corr(a, b):
        return correlate(b, a, mode="full", method="fft")

    n = corr(wx, wy)
    sx, sy = corr(x, wy), corr(wx, y)
    sxx, syy, sxy = corr(x * x, wy), corr(wx, y * y), corr(x, y)
    with np.errstate(invalid="ignore", divide="ignore"):
        cov = sxy - sx * sy / n
        var = (sxx - sx**2 / n) * (syy - sy**2 / n)
        ncc = cov / np.sqrt(np.maximum(var, 1e-30))
    ncc[np.round(n) < min_pairs] = np.nan
    return ncc


@dataclass
class _Streams:
    """The detected frames and the IMU, ready for fits at any lag."""

    t_video: np.ndarray  # detected frame times
    camera: Rotation  # camera <- object at those frames
    imu_t: np.ndarray
    imu: Slerp
    frame_s: float

    def __post_init__(self):
        self.period_s = float(np.median(np.diff(self.imu_t)))

    def at(self, lag: float, drift: float = 0.0) -> np.ndarray:
        """The IMU times of the frames at ``lag`` (the offset at the frames' mean time) and a rate error ``drift``."""
        return self.t_video + lag + drift * (self.t_video - self.t_video.mean())

    def inside(self, lag: float, drift: float = 0.0) -> np.ndarray:
        """The frames the IMU measured at ``lag``: within its recording and not in a dropout
        (a gap of more than ``IMU_DROPOUT_SAMPLES`` periods, where its rotation would be interpolated)."""
        shifted = self.at(lag, drift)
        after = np.clip(np.searchsorted(self.imu_t, shifted), 1, self.imu_t.size - 1)
        measured = (self.imu_t[after] - self.imu_t[after - 1]) <= IMU_DROPOUT_SAMPLES * self.period_s
        return (shifted >= self.imu_t[0]) & (shifted <= self.imu_t[-1]) & measured

    def quick(self, lag: float) -> float:
        """The RMS residual (rad) at ``lag`` of the hand-eye start alone (no least squares):
        cheap enough to judge every peak of the speed correlation."""
        keep = self.inside(lag)
        if keep.sum() < 10:
            return np.inf
        camera = self.camera[keep]
        imu = self.imu(self.t_video[keep] + lag)
        try:
            world, mount = _hand_eye(camera, imu, self.t_video[keep], self.frame_s)
        except DemonstrationError:
            return np.inf
        left = (camera.inv() * world * imu * mount).magnitude()
        return float(np.sqrt(np.mean(left**2)))

    def fit(self, lag: float, start: tuple[Rotation, Rotation] | None = None,
            drift: float = 0.0) -> tuple[float, Rotation, Rotation]:
        """(RMS residual in rad, world, mount) of the rotation fit at ``lag`` and ``drift``
        (module docstring, step 2)."""
        keep = self.inside(lag, drift)
        if keep.sum() < 10:
            return np.inf, Rotation.identity(), Rotation.identity()
        camera = self.camera[keep]
        imu = self.imu(self.at(lag, drift)[keep])
        world, mount = start if start is not None else _hand_eye(camera, imu, self.t_video[keep], self.frame_s)

        def residuals(x: np.ndarray) -> np.ndarray:
            return (camera.inv() * (world * Rotation.from_rotvec(x[:3])) * imu
                    * (Rotation.from_rotvec(x[3:]) * mount)).as_rotvec().ravel()

        fit = least_squares(residuals, np.zeros(6), loss="soft_l1", f_scale=np.deg2rad(1.0))
        world, mount = world * Rotation.from_rotvec(fit.x[:3]), Rotation.from_rotvec(fit.x[3:]) * mount
        left = (camera.inv() * world * imu * mount).magnitude()
        return float(np.sqrt(np.mean(left**2))), world, mount


IMU_DROPOUT_SAMPLES = 5  # a gap in the IMU's stream longer than this many of its periods is a dropout
MAX_DRIFT_PPM = 1000.0  # the IMU clock's rate error is searched within this (a small board's crystal: 10-300 ppm)
# and kept only when it lowers the squared residual by more than this many frames' worth (1/N each):
# a free rate fits noise by about one; on a 10 s take 300 ppm lowers it by 15 % (45 frames' worth of 300)
DRIFT_EVIDENCE_FRAMES = 10.0


def _with_drift(streams: _Streams, lag: float, start: tuple[Rotation, Rotation]) -> tuple[float, float]:
    """(lag, drift) refined together from (``lag``, 0) by the rotation fit's residual: the IMU's
    clock may run at another rate (drift ``MAX_DRIFT_PPM`` at most), so that a constant offset
    would be right only at the take's middle."""
    from scipy.optimize import minimize

    scale = np.array([1e-3, 1e-4])  # a millisecond, 100 ppm: steps of one size for the search

    def cost(x: np.ndarray) -> float:
        drift = float(np.clip(x[1] * scale[1], -1e-6 * MAX_DRIFT_PPM, 1e-6 * MAX_DRIFT_PPM))
        return streams.fit(lag + x[0] * scale[0], start, drift)[0]

    found = minimize(cost, np.zeros(2), method="Nelder-Mead", options={"xatol": 0.01, "fatol": 1e-9, "maxiter": 120})
    frames = int(streams.inside(lag).sum())
    constant = cost(np.zeros(2))
    if not (found.fun / constant) ** 2 < 1.0 - DRIFT_EVIDENCE_FRAMES / max(frames, 1):
        return lag, 0.0  # no evidence of another rate: the constant offset, as fitted
    x = found.x
    return lag + float(x[0]) * scale[0], float(np.clip(x[1] * scale[1], -1e-6 * MAX_DRIFT_PPM, 1e-6 * MAX_DRIFT_PPM))


def _hand_eye(camera: Rotation, imu: Rotation, t: np.ndarray, frame_s: float,
              pair_s: float = 0.2) -> tuple[Rotation, Rotation]:
    """A first (world, mount): the mounting from the axes of relative rotations over
    ``pair_s`` (object frame against IMU frame, aligned by SVD), the world as the chordal mean."""
    step = max(1, int(round(pair_s / frame_s)))
    a = (camera[:-step].inv() * camera[step:]).as_rotvec()  # object frame
    b = (imu[:-step].inv() * imu[step:]).as_rotvec()  # IMU frame: a = mount^-1 b
    keep = np.linalg.norm(b, axis=1) > np.deg2rad(2.0)
    if keep.sum() < 10:
        raise DemonstrationError("the take turns too little to find the IMU's mounting (need turns of a few degrees)")
    mount_inv, _ = Rotation.align_vectors(a[keep], b[keep])
    mount = mount_inv.inv()
    return (camera * mount.inv() * imu.inv()).mean(), mount


def _distance_to(t: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """Each of ``t``'s distance to the nearest of the sorted ``samples``."""
    after = np.clip(np.searchsorted(samples, t), 0, samples.size - 1)
    before = np.clip(after - 1, 0, samples.size - 1)
    return np.minimum(np.abs(t - samples[after]), np.abs(t - samples[before]))


def _sub_frame(streams: _Streams, lags: np.ndarray, values: np.ndarray, k: int) -> tuple[float, float]:
    """(lag, hand-eye residual) of the correlation peak ``k``: the parabola through it and its
    neighbours, then the residual minimised within a quarter frame of that."""
    lag, step = float(lags[k]), float(lags[1] - lags[0])
    if 0 < k < values.size - 1 and np.all(np.isfinite(values[k - 1 : k + 2])):
        y0, y1, y2 = values[k - 1 : k + 2]
        if y0 - 2 * y1 + y2 < 0:
            lag += float(np.clip(0.5 * (y0 - y2) / (y0 - 2 * y1 + y2), -0.5, 0.5)) * step
    best = minimize_scalar(streams.quick, bounds=(lag - step / 4, lag + step / 4), method="bounded",
                           options={"xatol": step / 50, "maxiter": 8})
    return float(best.x), float(best.fun)


def _tap_time(t: np.ndarray, speed: np.ndarray) -> float | None:
    """The time of the first tap: the first spike of ``speed`` (rad/s) above ``TAP_MIN_RAD_S``
    and ``TAP_THRESHOLD`` × its median over the ``TAP_QUIET_S`` before it (the instrument
    held still, then tapped), at that spike's maximum; None if there is none."""
    step = float(np.median(np.diff(t)))
    quiet = max(3, int(round(TAP_QUIET_S / step)))
    for k in np.flatnonzero(speed > TAP_MIN_RAD_S):
        before = speed[max(0, k - quiet) : k]
        if before.size >= 3 and speed[k] > TAP_THRESHOLD * max(float(np.median(before)), 1e-6):
            while k + 1 < speed.size and speed[k + 1] >= speed[k]:
                k += 1
            return float(t[k])
    return None


def estimate_imu_offset(t_video: np.ndarray, camera: Rotation, imu_t: np.ndarray, imu_rotation: Rotation, *,
                        sync: str | None = None, max_offset_s: float | None = None) -> ImuOffset:
    """The IMU's clock offset and its rotations to the camera (module docstring).
    ``t_video``/``camera``: detected frames (video time, camera <- object); ``imu_t``/
    ``imu_rotation``: IMU clock times and IMU world <- IMU. ``max_offset_s`` bounds |offset|
    when the clocks are known to be close (None: any). Raises :class:`DemonstrationError`
    when the offset is ambiguous (confidence below ``LOW_CONFIDENCE``)."""
    if sync not in (None, "tap"):
        raise DemonstrationError(f"sync must be None or 'tap', got {sync!r}")
    if t_video.size < 20:
        raise DemonstrationError("fewer than 20 detected frames: cannot align the IMU's clock")
    frame_s = float(np.median(np.diff(t_video)))
    streams = _Streams(t_video, camera, imu_t, Slerp(imu_t, imu_rotation), frame_s)
    # the camera's speed on a regular frame grid (gaps interpolated over, then masked)
    grid_v = t_video[0] + frame_s * np.arange(int(np.floor((t_video[-1] - t_video[0]) / frame_s)))
    mid = 0.5 * (t_video[:-1] + t_video[1:])
    seen = _speed(t_video, camera)
    paired = np.diff(t_video) < 1.5 * frame_s
    speed_v = np.interp(grid_v, mid[paired], seen[paired])
    near = _distance_to(grid_v, mid[paired]) < frame_s  # grid points inside a camera gap do not count
    grid_i = imu_t[0] + frame_s * np.arange(int(np.floor((imu_t[-1] - imu_t[0]) / frame_s)) + 1)
    speed_i = _speed(grid_i, streams.imu(grid_i))
    grid_i = 0.5 * (grid_i[:-1] + grid_i[1:])
    ncc = _masked_ncc(speed_v, near, speed_i, np.ones(speed_i.size, bool), int(MIN_OVERLAP * near.sum()))
    lags = (grid_i[0] - grid_v[0]) + frame_s * (np.arange(ncc.size) - (speed_v.size - 1))
    allowed = np.isfinite(ncc)
    if max_offset_s is not None:
        allowed &= np.abs(lags) <= float(max_offset_s) + frame_s
    tap = None
    if sync == "tap":
        tap_v, tap_i = _tap_time(mid[paired], seen[paired]), _tap_time(grid_i, speed_i)
        if tap_v is None or tap_i is None:
            raise DemonstrationError(
                f"sync='tap': no tap found in the {'video' if tap_v is None else 'IMU'} (a spike of the angular "
                f"speed above {TAP_MIN_RAD_S:g} rad/s and {TAP_THRESHOLD:g}x the speed of the {TAP_QUIET_S:g} s "
                "before it): hold the instrument still, tap it sharply, then play")
        tap = tap_i - tap_v
        allowed &= np.abs(lags - tap) <= 1.5 * frame_s
    if not allowed.any():
        raise DemonstrationError("the IMU's recording and the video do not overlap at any allowed offset "
                                 "(the video must lie at least half inside the IMU's time span)")
    whole = allowed & (lags + grid_v[0] >= imu_t[0]) & (lags + grid_v[-1] <= imu_t[-1])
    if whole.any():  # where the IMU covers the whole video, only those lags (a part overlap can fit by chance)
        allowed = whole
    values = np.where(allowed, ncc, -np.inf)
    peaks = np.flatnonzero((values >= np.roll(values, 1)) & (values >= np.roll(values, -1)) & allowed)
    peaks = peaks[values[peaks] >= CANDIDATE_RATIO * values[peaks].max()] if values[peaks].max() > 0 else peaks
    peaks = peaks[np.argsort(values[peaks])[::-1][:MAX_PEAKS]]  # an hour of IMU: the highest peaks only
    # every peak, cheaply, at its own sub-frame lag: the two grids' phases differ by up to half a frame,
    # where a fast shake is already several degrees off
    located = [_sub_frame(streams, lags, values, k) for k in peaks]
    judged = []
    for lag, _ in sorted(located, key=lambda c: c[1])[:MAX_CANDIDATES]:  # the best of them by the full fit
        residual, world, mount = streams.fit(lag)
        judged.append((lag, residual, world, mount))
    judged.sort(key=lambda c: c[1])
    lag0, _, world, mount = judged[0]
    # refine the best lag by the residual itself, within one frame interval
    best = minimize_scalar(lambda lag: streams.fit(lag, (world, mount))[0], bounds=(lag0 - frame_s, lag0 + frame_s),
                           method="bounded", options={"xatol": 1e-4})
    lag, drift = _with_drift(streams, float(best.x), (world, mount))
    residual, world, mount = streams.fit(lag, (world, mount), drift)
    candidates = [(lag, float(np.degrees(residual)))] + [(lag, float(np.degrees(r))) for lag, r, _, _
                                                                    in judged[1:]]
    second = candidates[1][1] if len(candidates) > 1 else np.inf
    confidence = float(1.0 - (candidates[0][1] / second) ** 2) if np.isfinite(second) and second > 0 else 1.0
    result = ImuOffset(lag - drift * float(streams.t_video.mean()), confidence, candidates[0][1], candidates,
                       "sync tap" if tap is not None else "rotation fit", world, mount, 1e6 * drift)
    if confidence < LOW_CONFIDENCE:
        listed = ", ".join(f"{lag:+.4f} s ({r:.2f} deg)" for lag, r in candidates[:4])
        raise DemonstrationError(
            f"the IMU's clock offset is ambiguous (confidence {confidence:.2f}): the offsets {listed} explain the take "
            "about equally well (a periodic shake repeats itself). Give the offset (imu_offset_s=SECONDS on the "
            "reader, -o imu_offset_s=SECONDS on the CLI) or record a sync tap at the start and pass sync=tap")
    return result


def fit_at_offset(t_video: np.ndarray, camera: Rotation, imu_t: np.ndarray, imu_rotation: Rotation,
                  offset_s: float) -> ImuOffset:
    """The rotation fit at a given offset (``imu_offset_s=``): no search, confidence 1."""
    frame_s = float(np.median(np.diff(t_video)))
    streams = _Streams(t_video, camera, imu_t, Slerp(imu_t, imu_rotation), frame_s)
    if streams.inside(float(offset_s)).sum() < 10:
        raise DemonstrationError(f"imu_offset_s={offset_s}: the IMU's recording ({imu_t[0]:.3f} to {imu_t[-1]:.3f} s "
                                 "on its clock) does not cover the video at that offset")
    residual, world, mount = streams.fit(float(offset_s))
    deg = float(np.degrees(residual))
    return ImuOffset(float(offset_s), 1.0, deg, [(float(offset_s), deg)], "given", world, mount)
