"""The servoj model fitted to a log of the user's own robot (``robot-calibrate``).

A log holds one row per control cycle, on the controller's clock: ``timestamp`` (RTDE's
controller time, s), ``command_q_0`` … ``command_q_5`` (what the program sent to servoj
that cycle, rad: the exported URScript writes it to the float output registers 0-5, so an
RTDE recording's ``output_double_register_0`` … ``_5`` columns serve as well) and
``actual_q_0`` … ``actual_q_5`` (RTDE's ``actual_q``, rad); other columns are ignored.

The fit, per joint, in two steps:

1. For every loop delay n (0-3 cycles) and transport delay m (0 to the best pure delay + n),
   the model's acceleration a = K (c_(k−m) − q_(k−n)) − K T q̇_(k−n) is linear in K and K T:
   a least-squares fit on the law averaged over two cycles, which the log's joints give
   exactly (:func:`_equation_fit`), gives K and T. Of the ``CANDIDATES_SIMULATED`` pairs that fit best, the one
   whose simulated joints come closest to ``actual_q`` wins.
2. The winner's K and T are refined on that output error (the model simulated from the log's
   first joints; Levenberg-Marquardt steps).

The result is a :class:`~percussion_gym.sim.controller.ServojParams` at the log's settings
(``rate_hz``, ``lookahead_s``, ``gain``: what the program sent), whose ``gain_scale`` and
``lookahead_scale`` carry the fitted K and T to other settings of the same robot.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from percussion_gym.errors import PercussionGymError
from percussion_gym.sim.controller import N_JOINTS, RATES_HZ, ServojController, ServojParams

COMMAND_COLUMNS = tuple(f"command_q_{j}" for j in range(N_JOINTS))
REGISTER_COLUMNS = tuple(f"output_double_register_{j}" for j in range(N_JOINTS))  # where the URScript writes them
ACTUAL_COLUMNS = tuple(f"actual_q_{j}" for j in range(N_JOINTS))
MAX_LOOP_CYCLES = 3
MAX_COMMAND_CYCLES = 12  # 96 ms at 125 Hz, 24 ms at 500 Hz: the transport delays the search starts from
CANDIDATES_SIMULATED = 12  # the delay pairs with the smallest equation error whose output error is simulated
RATE_TOLERANCE = 0.02  # the timestamps' median step may differ from 1 / rate by this fraction
MIN_EXCITATION_RAD = 2e-3  # a joint must be commanded through at least this RMS above 0.5 Hz to be identified


@dataclass(frozen=True)
class ControllerLog:
    """A log's columns: times (N,), commands and actual joints (N, 6), and its rate."""

    path: str
    t_s: np.ndarray
    command_q: np.ndarray
    actual_q: np.ndarray
    rate_hz: float


def read_log(path: str | Path, rate_hz: float | None = None) -> ControllerLog:
    """The log at ``path`` (module docstring), checked: every named column present and finite,
    times strictly increasing and one control period apart (the rate: ``rate_hz``, else the
    one of ``RATES_HZ`` the timestamps show). Errors name the file, the line and the column."""
    path = Path(path)
    if not path.is_file():
        raise PercussionGymError(f"{path}: no such log")
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = [h.strip() for h in next(reader, [])]
        commands = REGISTER_COLUMNS if set(REGISTER_COLUMNS) <= set(header) and not set(COMMAND_COLUMNS) & set(header) \
            else COMMAND_COLUMNS
        missing = [c for c in ("timestamp", *commands, *ACTUAL_COLUMNS) if c not in header]
        if missing:
            raise PercussionGymError(f"{path}: missing column(s) {missing}; a log needs timestamp, "
                                     "command_q_0..5 (or output_double_register_0..5) and actual_q_0..5")
        columns = [header.index(c) for c in ("timestamp", *commands, *ACTUAL_COLUMNS)]
        rows = []
        for line, row in enumerate(reader, start=2):
            values = []
            for name, k in zip(("timestamp", *commands, *ACTUAL_COLUMNS), columns):
                try:
                    value = float(row[k])
                except (IndexError, ValueError):
                    raise PercussionGymError(f"{path}, line {line}, column {name}: expected a number, "
                                             f"got {row[k] if k < len(row) else 'nothing'!r}") from None
                if not math.isfinite(value):
                    raise PercussionGymError(f"{path}, line {line}, column {name}: {value} is not a finite number")
                values.append(value)
            rows.append(values)
    if len(rows) < 100:
        raise PercussionGymError(f"{path}: {len(rows)} rows; a log needs at least 100 control cycles")
    data = np.asarray(rows)
    t = data[:, 0]
    steps = np.diff(t)
    if np.any(steps <= 0):
        bad = int(np.flatnonzero(steps <= 0)[0]) + 3  # the line of the later row
        raise PercussionGymError(f"{path}, line {bad}: timestamp {t[bad - 2]} does not increase")
    measured = 1.0 / float(np.median(steps))
    if rate_hz is None:
        rate_hz = min(RATES_HZ, key=lambda r: abs(r - measured))
    if abs(measured - rate_hz) > RATE_TOLERANCE * rate_hz:
        raise PercussionGymError(f"{path}: the timestamps are {1e3 / measured:.3f} ms apart ({measured:.1f} Hz), "
                                 f"not the rate {rate_hz:g} Hz's {1e3 / rate_hz:.3f} ms")
    return ControllerLog(str(path), t, data[:, 1:7], data[:, 7:13], float(rate_hz))


def _excitation_rad(command_q: np.ndarray, rate_hz: float) -> np.ndarray:
    """Each joint's command RMS above 0.5 Hz, rad."""
    from scipy.signal import butter, sosfiltfilt

    sos = butter(2, 0.5, "highpass", fs=rate_hz, output="sos")
    return np.sqrt(np.mean(sosfiltfilt(sos, command_q, axis=0) ** 2, axis=0))


def simulate(params: ServojParams, log: ControllerLog) -> np.ndarray:
    """The model's joints at the log's cycles (N, 6), from its first actual joints at rest."""
    return ServojController(params, log.actual_q[0]).play(log.command_q)


def rms_error_rad(predicted: np.ndarray, log: ControllerLog) -> float:
    return float(np.sqrt(np.mean((predicted - log.actual_q) ** 2)))


def pure_delay(log: ControllerLog) -> tuple[int, float]:
    """The best constant delay (cycles, up to 0.2 s) of actual = command, and its RMS error on ``log``."""
    errors = [rms_error_rad(_delayed(log.command_q, d), log) for d in range(int(0.2 * log.rate_hz) + 1)]
    best = int(np.argmin(errors))
    return best, float(errors[best])


def _delayed(command_q: np.ndarray, cycles: int) -> np.ndarray:
    return np.vstack([np.repeat(command_q[:1], cycles, axis=0), command_q[: command_q.shape[0] - cycles]])


def _equation_fit(log: ControllerLog, n: int, m: int) -> tuple[np.ndarray, np.ndarray, float]:
    """K and T per joint for delays (n, m) by least squares on the model's law averaged over
    two cycles, which the log's joints give exactly (the acceleration held per cycle):
    (q_(k+2) − 2 q_(k+1) + q_k) / h² = K (c̄ − q̄) − K T (q_(k+1−n) − q_(k−n)) / h, with c̄ the mean
    of c_(k−m), c_(k+1−m) and q̄ of q_(k−n), q_(k+1−n); and the fit's relative residual."""
    h = 1.0 / log.rate_hz
    q, command = log.actual_q, log.command_q
    k = np.arange(max(n, m), q.shape[0] - 2)
    mean_acceleration = (q[k + 2] - 2.0 * q[k + 1] + q[k]) / (h * h)
    seen = 0.5 * (q[k - n] + q[k + 1 - n])
    speed = (q[k + 1 - n] - q[k - n]) / h
    sent = 0.5 * (command[k - m] + command[k + 1 - m])
    stiffness, lookahead, residual = np.empty(N_JOINTS), np.empty(N_JOINTS), 0.0
    for j in range(N_JOINTS):
        X = np.column_stack([sent[:, j] - seen[:, j], -speed[:, j]])
        (alpha, beta), *_ = np.linalg.lstsq(X, mean_acceleration[:, j], rcond=None)
        stiffness[j] = max(float(alpha), 1.0)
        lookahead[j] = float(np.clip(beta / stiffness[j], 1e-4, 1.0))
        fitted = X @ [alpha, beta] - mean_acceleration[:, j]
        residual += float(np.sum(fitted**2) / max(np.sum(mean_acceleration[:, j] ** 2), 1e-30))
    return stiffness, lookahead, residual


def _params(log: ControllerLog, lookahead_s: float, gain: float, n: int, m: int,
            stiffness: np.ndarray, lookahead: np.ndarray) -> ServojParams:
    return ServojParams(log.rate_hz, lookahead_s, gain, gain_scale=tuple(stiffness / gain),
                        lookahead_scale=tuple(lookahead / lookahead_s), loop_delay_s=n / log.rate_hz,
                        command_delay_s=m / log.rate_hz)


def _refine(log: ControllerLog, lookahead_s: float, gain: float, n: int, m: int, stiffness: np.ndarray,
            lookahead: np.ndarray, moving: np.ndarray, iterations: int = 30) -> tuple[np.ndarray, np.ndarray]:
    """K and T refined on the output error by Levenberg-Marquardt steps. The joints are
    independent, so one simulation with every joint's K (or T) nudged gives every joint's
    derivative: three simulations a step, whatever the joint count."""
    x = np.log(np.vstack([stiffness, lookahead]))  # (2, 6)

    def predict(x):
        with np.errstate(all="ignore"):
            return simulate(_params(log, lookahead_s, gain, n, m, np.exp(x[0]), np.exp(x[1])), log)

    def cost(r):
        return np.sum(np.where(np.isfinite(r), r, 1.0) ** 2, axis=0)

    residual = predict(x) - log.actual_q
    damping = np.full(N_JOINTS, 1e-3)
    for _ in range(iterations):
        eps = 1e-4
        # (parameter, cycle, joint): every joint's derivative by K, then by T, one simulation each
        jac = np.stack([(predict(x + eps * np.eye(2)[i][:, None]) - log.actual_q - residual) / eps for i in range(2)])
        JtJ = np.einsum("inj,knj->jik", jac, jac)  # (joint, 2, 2)
        Jtr = np.einsum("inj,nj->ji", jac, residual)  # (joint, 2)
        step = np.zeros_like(x)
        for j in np.flatnonzero(moving):
            step[:, j] = -np.linalg.solve(JtJ[j] + damping[j] * np.diag(np.diag(JtJ[j]) + 1e-12), Jtr[j])
        trial = predict(x + step) - log.actual_q
        better = cost(trial) < cost(residual)
        x[:, better] += step[:, better]
        residual[:, better] = trial[:, better]
        damping = np.where(better, damping / 3.0, damping * 4.0)
        if np.all(np.abs(step[:, moving]) < 1e-5):
            break
    return np.exp(x[0]), np.exp(x[1])


def fit_controller(log: ControllerLog, *, lookahead_s: float = 0.1, gain: float = 300.0) -> tuple[ServojParams, dict]:
    """The family's parameters fitted to ``log`` (module docstring), with the program's
    settings ``lookahead_s`` and ``gain`` (what it sent); the parameters and a report."""
    excitation = _excitation_rad(log.command_q, log.rate_hz)
    if np.all(excitation < MIN_EXCITATION_RAD):
        raise PercussionGymError(f"{log.path}: too little excitation to identify the controller: no joint is "
                                 f"commanded through {1e3 * MIN_EXCITATION_RAD:.0f} mrad RMS above 0.5 Hz "
                                 f"(largest {1e3 * float(excitation.max()):.2f} mrad); log a shake")
    delay, delay_error = pure_delay(log)
    # the model's delay is about T - n h + m h, and T >= 0: m reaches at most the pure delay + n
    candidates = [(_equation_fit(log, n, m), n, m) for n in range(MAX_LOOP_CYCLES + 1)
                  for m in range(min(delay + n, MAX_COMMAND_CYCLES * 4) + 1)]
    candidates.sort(key=lambda c: c[0][2])
    best = None
    for (stiffness, lookahead, _), n, m in candidates[:CANDIDATES_SIMULATED]:
        try:
            params = _params(log, lookahead_s, gain, n, m, stiffness, lookahead)
        except PercussionGymError:
            continue
        with np.errstate(all="ignore"):
            error = rms_error_rad(simulate(params, log), log)
        if math.isfinite(error) and (best is None or error < best[0]):
            best = (error, n, m, stiffness, lookahead)
    if best is None:
        raise PercussionGymError(f"{log.path}: no delay gave a finite fit")
    _, n, m, stiffness, lookahead = best
    moving = excitation >= MIN_EXCITATION_RAD  # a joint barely commanded keeps its equation-error fit
    stiffness, lookahead = _refine(log, lookahead_s, gain, n, m, stiffness, lookahead, moving)
    params = _params(log, lookahead_s, gain, n, m, stiffness, lookahead)
    report = {"rate_hz": log.rate_hz, "loop_delay_cycles": n, "command_delay_cycles": m,
              "stiffness_per_s2": stiffness.tolist(), "model_lookahead_s": lookahead.tolist(),
              "excitation_rad": excitation.tolist(),
              "rms_error_rad": {"model": rms_error_rad(simulate(params, log), log),
                                "ideal": rms_error_rad(log.command_q, log),
                                "pure_delay": delay_error, "pure_delay_cycles": delay}}
    return params, report


def check_on(params: ServojParams, log: ControllerLog, delay_cycles: int) -> tuple[np.ndarray, dict]:
    """The fitted model's prediction of another log's actual joints, and its RMS error beside
    ideal tracking's and the fit log's pure delay's."""
    predicted = simulate(params, log)
    return predicted, {"model": rms_error_rad(predicted, log), "ideal": rms_error_rad(log.command_q, log),
                       "pure_delay": rms_error_rad(_delayed(log.command_q, delay_cycles), log)}
