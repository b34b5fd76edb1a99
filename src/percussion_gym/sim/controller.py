"""The UR controller the exported program meets: URScript ``servoj`` as a model, a part
chosen by name (``"ideal"``, ``"servoj:RATE:LOOKAHEAD:GAIN"``, a dict or a JSON file).

The exported program streams ``servoj(q, 0, 0, t, lookahead_time, gain)`` once per control
cycle (``t`` = 1 / rate: 125 Hz on a CB3, 500 Hz on an e-Series). What the joints then do
is not published. UR's own description (URScript manual, ``servoj``): lookahead "projects
the current position forward using the current velocity", gain is proportional, and a
high gain or a short lookahead can make the arm vibrate. Measured from outside: a UR10e at
500 Hz with lookahead 0.03 s and gain 1200 lags its commands by about 34 ms, 4-6 ms of it
communication (Universal_Robots_Client_Library issue #86); a UR5 CB3 at 125 Hz with 0.03 /
2000 by about 35 ms (Universal_Robots_ROS2_Driver issue #1311).

The family modelled here, per joint, one step per control cycle of ``h`` = 1 / rate s:

    a_k = K · (c_(k−m) − (q_(k−n) + T · q̇_(k−n))),     q, q̇ integrated over h at a_k

* ``c``: the command of each cycle, held for the cycle (the controller's sample and hold);
* ``T`` = ``lookahead_s`` × ``lookahead_scale``, the lookahead acting on the *measured* joint;
* ``K`` = ``gain`` × ``gain_scale`` (1/s²). The gain's units are undocumented: ``gain_scale``
  1 is a hypothesis, which ``robot-calibrate`` replaces by a fit to a log of the robot (and
  ``lookahead_scale`` too: both scales carry a fitted model to other settings);
* ``n`` = ``loop_delay_s`` / h cycles: the measured joint is that old (default one cycle:
  the encoder reading of the previous cycle). With the delay inside the loop a high gain or
  a short lookahead can ring, as UR warns; the same formula with the delay outside cannot;
* ``m`` = ``command_delay_s`` / h cycles of transport before the command reaches the loop
  (default 0: the exported program runs on the controller itself; a host streaming over
  RTDE adds its 4-6 ms).

Its low-frequency delay (:func:`low_frequency_delay_s`) is about ``T − loop_delay_s +
command_delay_s``: with 5 ms of transport the two measured settings give 0.032 s (500 Hz,
0.03 / 1200; measured about 0.034 s) and 0.030 s (125 Hz, 0.03 / 2000; measured about
0.035 s). This is one plausible model consistent with the public figures, a hypothesis, not
a measured UR3: no public frequency response exists.

"Vibrates" (:func:`vibrates`): the model is unstable, or its frequency response has a peak
of more than ``VIBRATION_PEAK_DB`` (3 dB), or a step overshoots by more than
``VIBRATION_OVERSHOOT`` (10 %).

The model's output is the joint *motion*; the simulated arm's servos then follow that
motion (the dynamics are counted once). A :class:`ServojController` keeps its state across
calls, so a piece played window by window moves as if played at once.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from percussion_gym.errors import PercussionGymError

RATES_HZ = (125.0, 500.0)  # CB3, e-Series: the servoj periods URScript accepts (t = 0.008, 0.002 s)
LOOKAHEAD_RANGE_S = (0.03, 0.2)  # what URScript and the drivers accept
GAIN_RANGE = (100.0, 2000.0)
URSCRIPT_DEFAULT = {"rate_hz": 125.0, "lookahead_s": 0.1, "gain": 300.0}  # URScript's and ur_rtde's example
DRIVER_FAST = {"rate_hz": 125.0, "lookahead_s": 0.03, "gain": 2000.0}  # the ROS drivers' fast tracking
# the export defaults (docs/results/controller.md): the settings that keep the most sound without
# vibrating, at each stream rate; their names stand for them wherever a controller is given
EXPORT_DEFAULTS = {"cb3": "servoj:125:0.05:1000", "e-series": "servoj:500:0.03:2000"}
# controller="randomized": each episode draws one of RANDOMIZED_POOL, the settings of a grid over
# the ranges (125 Hz: the CB3 arm) that do not vibrate, outside the held-out region (lookahead
# 0.06-0.09 s x gain 400-900), from which RANDOMIZED_HELD_OUT tests what a search learnt
RANDOMIZED = "randomized"
RANDOMIZED_POOL = ("servoj:125:0.04:1500", "servoj:125:0.05:1000", "servoj:125:0.05:1500", "servoj:125:0.1:300",
                   "servoj:125:0.1:600", "servoj:125:0.1:1000", "servoj:125:0.15:300", "servoj:125:0.15:600",
                   "servoj:125:0.2:300")
HELD_OUT_REGION = {"lookahead_s": (0.06, 0.09), "gain": (400.0, 900.0)}
RANDOMIZED_HELD_OUT = ("servoj:125:0.065:500", "servoj:125:0.075:700", "servoj:125:0.085:850")
VIBRATION_PEAK_DB = 3.0
VIBRATION_OVERSHOOT = 0.10
N_JOINTS = 6
FORMAT = "percussion_gym.controller/1"


def _per_joint(name: str, value, low: float | None = None, high: float | None = None) -> tuple[float, ...]:
    """``value`` (a number or six) as six floats, each finite and within [low, high]."""
    array = np.broadcast_to(np.asarray(value, dtype=np.float64), (N_JOINTS,)) if np.size(value) in (1, N_JOINTS) \
        else None
    if array is None or not np.all(np.isfinite(array)):
        raise PercussionGymError(f"controller {name} must be a finite number or six of them, got {value!r}")
    if (low is not None and np.any(array < low)) or (high is not None and np.any(array > high)):
        raise PercussionGymError(f"controller {name} must lie in [{low}, {high}], got {value!r}")
    return tuple(float(v) for v in array)


@dataclass(frozen=True)
class ServojParams:
    """One servoj model (module docstring); every per-joint field holds six values."""

    rate_hz: float
    lookahead_s: tuple[float, ...]
    gain: tuple[float, ...]
    gain_scale: tuple[float, ...] = (1.0,) * N_JOINTS  # K = gain x gain_scale, 1/s²
    lookahead_scale: tuple[float, ...] = (1.0,) * N_JOINTS  # the model's T = lookahead_s x lookahead_scale
    loop_delay_s: tuple[float, ...] | None = None  # None: one control period
    command_delay_s: float = 0.0

    def __post_init__(self) -> None:
        if self.rate_hz not in RATES_HZ:
            raise PercussionGymError(f"controller rate_hz must be one of {RATES_HZ} (CB3, e-Series), got {self.rate_hz!r}")
        object.__setattr__(self, "lookahead_s", _per_joint("lookahead_s", self.lookahead_s, *LOOKAHEAD_RANGE_S))
        object.__setattr__(self, "gain", _per_joint("gain", self.gain, *GAIN_RANGE))
        object.__setattr__(self, "gain_scale", _per_joint("gain_scale", self.gain_scale, 1e-6, None))
        object.__setattr__(self, "lookahead_scale", _per_joint("lookahead_scale", self.lookahead_scale, 0.0, None))
        loop = self.period_s if self.loop_delay_s is None else self.loop_delay_s
        object.__setattr__(self, "loop_delay_s", _per_joint("loop_delay_s", loop, 0.0, 0.1))
        if not (math.isfinite(self.command_delay_s) and 0.0 <= self.command_delay_s <= 0.25):
            raise PercussionGymError(f"controller command_delay_s must be in [0, 0.25] s, got {self.command_delay_s!r}")

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def stiffness(self) -> np.ndarray:
        """K per joint, 1/s²."""
        return np.asarray(self.gain) * np.asarray(self.gain_scale)

    @property
    def model_lookahead_s(self) -> np.ndarray:
        """T per joint, s."""
        return np.asarray(self.lookahead_s) * np.asarray(self.lookahead_scale)

    @property
    def loop_cycles(self) -> np.ndarray:
        return np.rint(np.asarray(self.loop_delay_s) * self.rate_hz).astype(int)

    @property
    def command_cycles(self) -> int:
        return int(round(self.command_delay_s * self.rate_hz))

    def as_dict(self) -> dict:
        return {"kind": "servoj", **asdict(self)}

    def name(self) -> str:
        """``servoj:RATE:LOOKAHEAD:GAIN`` when every joint is alike and the rest is default, else ``servoj(...)``."""
        same = len(set(self.lookahead_s)) == 1 and len(set(self.gain)) == 1 and set(self.gain_scale) == {1.0} \
            and set(self.lookahead_scale) == {1.0}
        default = set(self.loop_delay_s) == {self.period_s} and self.command_delay_s == 0.0
        if same and default:
            return f"servoj:{self.rate_hz:g}:{self.lookahead_s[0]:g}:{self.gain[0]:g}"
        return "servoj(" + json.dumps(self.as_dict(), sort_keys=True) + ")"


def parse_controller(spec) -> ServojParams | None:
    """A controller from its spec: ``"ideal"`` (None: the joints follow the command
    exactly, as the env's early versions simulated); ``"servoj:RATE:LOOKAHEAD:GAIN"`` or the
    name of an export default (``"cb3"``, ``"e-series"``: :data:`EXPORT_DEFAULTS`); a dict of
    :class:`ServojParams` fields (``"kind": "servoj"`` optional); or a path to a JSON file
    holding such a dict (``"format": FORMAT``). A bad spec raises naming it."""
    if spec is None or spec == "ideal":
        return None
    if isinstance(spec, str) and spec in EXPORT_DEFAULTS:
        return parse_controller(EXPORT_DEFAULTS[spec])
    if spec == RANDOMIZED:
        raise PercussionGymError("'randomized' is a pool of controllers the env draws from per episode "
                                 "(RANDOMIZED_POOL); one program plays through one controller: give its spec")
    if isinstance(spec, ServojParams):
        return spec
    if isinstance(spec, dict):
        fields = {k: v for k, v in spec.items() if k not in ("kind", "format", "report")}
        if spec.get("kind", "servoj") != "servoj":
            raise PercussionGymError(f"controller kind must be 'servoj', got {spec.get('kind')!r}")
        unknown = sorted(set(fields) - set(ServojParams.__dataclass_fields__))
        if unknown:
            raise PercussionGymError(f"controller: unknown fields {unknown}; known: {sorted(ServojParams.__dataclass_fields__)}")
        try:
            return ServojParams(**fields)
        except TypeError as exc:
            raise PercussionGymError(f"controller {spec!r}: {exc}") from None
    if isinstance(spec, str) and spec.startswith("servoj:"):
        parts = spec.split(":")[1:]
        try:
            rate, lookahead, gain = (float(p) for p in parts)
        except ValueError:
            raise PercussionGymError(f"controller {spec!r}: expected servoj:RATE:LOOKAHEAD:GAIN, "
                                     "e.g. servoj:125:0.1:300") from None
        return ServojParams(rate, lookahead, gain)
    if isinstance(spec, (str, Path)) and Path(spec).suffix == ".json":
        path = Path(spec)
        if not path.is_file():
            raise PercussionGymError(f"controller {path}: no such file")
        try:
            data = json.loads(path.read_text())
        except ValueError as exc:
            raise PercussionGymError(f"controller {path}: not JSON ({exc})") from None
        if not isinstance(data, dict) or data.get("format") != FORMAT:
            raise PercussionGymError(f"{path}: not a controller file (expected \"format\": \"{FORMAT}\")")
        return parse_controller(data)
    raise PercussionGymError(f"controller {spec!r}: expected 'ideal', 'cb3', 'e-series', 'servoj:RATE:LOOKAHEAD:GAIN', "
                             "a dict or a .json file")


class ServojController:
    """The joints' motion under servoj (module docstring), one control cycle at a time,
    with its state (joints, speeds, the delay lines, its clock) kept across calls."""

    def __init__(self, params: ServojParams, q0, qd0=None, t0_s: float = 0.0):
        self.params = params
        self.time_s = float(t0_s)  # the next cycle's start
        q0 = np.asarray(q0, dtype=np.float64).reshape(N_JOINTS)
        qd0 = np.zeros(N_JOINTS) if qd0 is None else np.asarray(qd0, dtype=np.float64).reshape(N_JOINTS)
        self.q, self.qd = q0.copy(), qd0.copy()
        self._depth = int(params.loop_cycles.max()) + 1
        self._seen_q = np.tile(q0, (self._depth, 1))  # the last readings, a ring: row _now is the current one
        self._seen_qd = np.tile(qd0, (self._depth, 1))
        self._now = 0
        self._in_transport = [q0.copy() for _ in range(params.command_cycles)]  # oldest first
        self._joints = np.arange(N_JOINTS)
        self._last = None  # the last cycle played: (start s, q, qd, acceleration)
        self._last_command = None
        self._q0 = q0.copy()

    def last_command(self) -> np.ndarray:
        """The command the last cycle was sent (before any: the start joints)."""
        return (self._q0 if self._last_command is None else self._last_command).copy()

    def cycles_until(self, t_end_s: float) -> np.ndarray:
        """The start times of the cycles :meth:`follow` plays to reach ``t_end_s``, s."""
        h = self.params.period_s
        n = int(np.floor((t_end_s - self.time_s) / h + 1e-9)) + 1
        return self.time_s + h * np.arange(max(n, 0))

    def _run(self, commands: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Play one cycle per row of ``commands`` (N, 6): the joints, speeds and accelerations
        at each cycle's start (N, 6) each."""
        p = self.params
        h, stiffness, lookahead = p.period_s, p.stiffness, p.model_lookahead_s
        lag = p.loop_cycles
        n = commands.shape[0]
        qs, qds, accels = np.empty((n, N_JOINTS)), np.empty((n, N_JOINTS)), np.empty((n, N_JOINTS))
        q, qd = self.q, self.qd
        for k in range(n):
            if self._in_transport:
                self._in_transport.append(commands[k])
                command = self._in_transport.pop(0)
            else:
                command = commands[k]
            rows = (self._now - lag) % self._depth
            a = stiffness * (command - (self._seen_q[rows, self._joints] + lookahead * self._seen_qd[rows, self._joints]))
            qs[k], qds[k], accels[k] = q, qd, a
            q = q + h * qd + (0.5 * h * h) * a
            qd = qd + h * a
            self._now = (self._now + 1) % self._depth
            self._seen_q[self._now], self._seen_qd[self._now] = q, qd
        self.q, self.qd = q, qd
        if n:
            self._last = (self.time_s + (n - 1) * h, qs[-1], qds[-1], accels[-1])
            self.time_s += n * h
        return qs, qds, accels

    def step(self, command_q) -> np.ndarray:
        """One control cycle with ``command_q`` (6,) sent at its start: the joints at that
        start (what RTDE's ``actual_q`` reads beside the command), then the cycle is played."""
        return self._run(np.asarray(command_q, dtype=np.float64).reshape(1, N_JOINTS))[0][0]

    def play(self, command_q: np.ndarray) -> np.ndarray:
        """The joints (N, 6) at the start of each of N cycles with the commands ``command_q`` (N, 6)."""
        return self._run(np.asarray(command_q, dtype=np.float64).reshape(-1, N_JOINTS))[0]

    def follow(self, t_s: np.ndarray, q: np.ndarray, qd: np.ndarray,
               commands: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, float]:
        """Stream the program (``q``, ``qd`` (N, 6) at times ``t_s``, a cubic Hermite between
        samples) as servoj commands, one per control cycle from :attr:`time_s` to ``t_s[-1]``,
        and return the joints' motion at ``t_s`` (q, q̇: exact within each cycle, whose
        acceleration is held) and the commands' largest joint speed over the UR3's limit
        (a ratio; above 1 a real controller stops the program). ``t_s[0]`` must not precede
        the last cycle played. ``commands``: the cycles' commands (:meth:`cycles_until`)
        when they are not the program's own samples (a model inversion's)."""
        from scipy.interpolate import CubicHermiteSpline

        from percussion_gym.robot.ur3 import MAX_JOINT_SPEED_RAD_S

        t = np.asarray(t_s, dtype=np.float64)
        h = self.params.period_s
        cycles = self.cycles_until(t[-1])
        if commands is None:
            commands = CubicHermiteSpline(t, q, qd, axis=0)(cycles) if cycles.size else np.zeros((0, N_JOINTS))
        elif np.shape(commands) != (cycles.size, N_JOINTS):
            raise PercussionGymError(f"expected {cycles.size} commands (one per cycle), got {np.shape(commands)}")
        sent = commands if self._last_command is None else np.vstack([self._last_command, commands])
        ratio = float(np.max(np.abs(np.diff(sent, axis=0)) / h / np.asarray(MAX_JOINT_SPEED_RAD_S), initial=0.0))
        before = self._last
        qs, qds, accels = self._run(commands)
        if commands.size:
            self._last_command = commands[-1]
        if before is not None:  # the cycle running when this stretch starts
            cycles, qs = np.concatenate([[before[0]], cycles]), np.vstack([before[1], qs])
            qds, accels = np.vstack([before[2], qds]), np.vstack([before[3], accels])
        if cycles.size == 0 or t[0] < cycles[0] - 1e-9:
            raise PercussionGymError(f"the program at {t[0]:.6f} s starts before the controller's last cycle")
        j = np.clip(np.searchsorted(cycles, t + 1e-12, side="right") - 1, 0, cycles.size - 1)
        dt = (t - cycles[j])[:, None]
        return qs[j] + qds[j] * dt + 0.5 * accels[j] * dt**2, qds[j] + accels[j] * dt, ratio


def joint_motion(t_s: np.ndarray, command_q: np.ndarray, rate_hz: float, params: ServojParams | None) -> np.ndarray:
    """The actual joints (N, 6) at the control cycles ``t_s`` (N,), uniformly ``1 / rate_hz``
    apart, for the commands ``command_q`` (N, 6) sent at them, starting at rest on the first
    command; ``params`` None is the ideal controller (actual = command)."""
    t = np.asarray(t_s, dtype=np.float64)
    command_q = np.asarray(command_q, dtype=np.float64)
    if command_q.ndim != 2 or command_q.shape != (t.size, N_JOINTS):
        raise PercussionGymError(f"expected t (N,) and command_q (N, 6), got {t.shape} and {command_q.shape}")
    if t.size > 1 and not np.allclose(np.diff(t), 1.0 / rate_hz, rtol=1e-6, atol=1e-9):
        raise PercussionGymError(f"the commands must be {1.0 / rate_hz:g} s apart (rate {rate_hz:g} Hz)")
    if params is None:
        return command_q.copy()
    if not math.isclose(rate_hz, params.rate_hz):
        raise PercussionGymError(f"the commands' rate {rate_hz:g} Hz is not the controller's {params.rate_hz:g} Hz")
    return ServojController(params, command_q[0]).play(command_q)


def frequency_response(params: ServojParams, frequencies_hz: np.ndarray, joint: int = 0) -> np.ndarray:
    """The model's complex response Q/C of ``joint`` at ``frequencies_hz`` (below the
    Nyquist rate), from its z-transform: with P(z) = h²(z + 1) / (2 (z − 1)²) and
    G(z) = P(z) + T h / (z − 1), Q/C = K z⁻ᵐ P / (1 + K z⁻ⁿ G)."""
    h, T = params.period_s, params.model_lookahead_s[joint]
    K, n, m = params.stiffness[joint], params.loop_cycles[joint], params.command_cycles
    z = np.exp(1j * 2.0 * np.pi * np.asarray(frequencies_hz, dtype=np.float64) * h)
    plant = h * h * (z + 1.0) / (2.0 * (z - 1.0) ** 2)
    loop = plant + T * h / (z - 1.0)
    return K * z ** (-m) * plant / (1.0 + K * z ** (-n) * loop)


def is_stable(params: ServojParams, joint: int = 0) -> bool:
    """Whether the closed loop's poles lie inside the unit circle: the roots of
    2 zⁿ (z − 1)² + K (h² (z + 1) + 2 T h (z − 1))."""
    h, T = params.period_s, params.model_lookahead_s[joint]
    K, n = params.stiffness[joint], int(params.loop_cycles[joint])
    poly = np.polymul(np.array([2.0] + [0.0] * n), np.array([1.0, -2.0, 1.0]))
    feedback = K * np.array([h * h + 2.0 * T * h, h * h - 2.0 * T * h])
    poly[-2:] += feedback
    return bool(np.all(np.abs(np.roots(poly)) < 1.0 - 1e-9))


def response_peak_db(params: ServojParams, joint: int = 0) -> float:
    """The largest gain of the frequency response, dB (0 for a response that never exceeds 1)."""
    f = np.geomspace(0.01, 0.49 * params.rate_hz, 4000)
    return float(20.0 * np.log10(np.max(np.abs(frequency_response(params, f, joint)))))


def step_overshoot(params: ServojParams, joint: int = 0, duration_s: float = 2.0) -> float:
    """A unit step's overshoot (fraction of the step) of ``joint``."""
    n = int(round(duration_s * params.rate_hz))
    command = np.zeros((n, N_JOINTS))
    command[1:, joint] = 1.0
    q = ServojController(params, np.zeros(N_JOINTS)).play(command)[:, joint]
    return float(max(0.0, np.max(q) - 1.0)) if np.all(np.isfinite(q)) else math.inf


def vibrates(params: ServojParams) -> bool:
    """Unstable, or a response peak over ``VIBRATION_PEAK_DB``, or a step overshoot over
    ``VIBRATION_OVERSHOOT``, on any joint."""
    return any(not is_stable(params, j) or response_peak_db(params, j) > VIBRATION_PEAK_DB
               or step_overshoot(params, j) > VIBRATION_OVERSHOOT for j in range(N_JOINTS))


def low_frequency_delay_s(params: ServojParams, joint: int = 0) -> float:
    """The response's delay at low frequency (its phase slope near 0.1 Hz), s."""
    f = np.array([0.05, 0.1])
    phase = np.unwrap(np.angle(frequency_response(params, f, joint)))
    return float(-(phase[1] - phase[0]) / (2.0 * np.pi * (f[1] - f[0])))


# what a policy is told of the controller (envs v11+, the observation's "controller" slice): per
# joint, the model's low-frequency delay / CONTROLLER_DELAY_UNIT_S and its response's gain and
# phase lag (cycles) at these frequencies, where the built-ins' strokes are (2-4 Hz); the
# response, not the settings, so that a fitted file (gain and lookahead scales, delays) tells
# its robot as a servoj spec does
OBSERVED_FREQUENCIES_HZ = (2.0, 4.0)
CONTROLLER_DELAY_UNIT_S = 0.1
N_CONTROLLER_FEATURES = 1 + 2 * len(OBSERVED_FREQUENCIES_HZ)


def controller_features(params: ServojParams | None) -> np.ndarray:
    """(6, N_CONTROLLER_FEATURES): per joint [delay / 0.1 s, |H(2 Hz)|, lag(2 Hz), |H(4 Hz)|,
    lag(4 Hz)] (lag in cycles, ≥ 0 for a lagging joint); the ideal controller (None) is
    [0, 1, 0, 1, 0] on every joint."""
    out = np.zeros((N_JOINTS, N_CONTROLLER_FEATURES))
    out[:, 1::2] = 1.0
    if params is None:
        return out
    grid = np.geomspace(0.05, max(OBSERVED_FREQUENCIES_HZ), 64)  # the phase unwrapped from near 0 Hz up
    at = [int(np.argmin(np.abs(grid - f))) for f in OBSERVED_FREQUENCIES_HZ]
    grid[at] = OBSERVED_FREQUENCIES_HZ
    for j in range(N_JOINTS):
        response = frequency_response(params, grid, j)
        out[j, 0] = low_frequency_delay_s(params, j) / CONTROLLER_DELAY_UNIT_S
        out[j, 1::2] = np.abs(response[at])
        out[j, 2::2] = -np.unwrap(np.angle(response))[at] / (2.0 * np.pi)
    return out
