"""Objects sliding on a moving, vibrating tray: stick-slip Coulomb friction in the tray plane.

Each object is a point at its centroid c (tray frame), moving in the tray plane with
relative velocity v (tray frame). With R, omega, alpha the tray's rotation, angular
velocity and acceleration, a_o its origin's acceleration, and r = R c, the specific force
the tray must supply for the object to keep its relative motion is

    A = a_o + alpha x r + omega x (omega x r) + 2 omega x (R v) - g

(the planner's inertial acceleration, plus the Coriolis term of the sliding object). The
normal force per unit mass is A.n plus the tray's vibration, the tangential demand the rest
of A (plus tangential vibration). Stuck, an object stays stuck while the demand is within
mu_s times the normal part; sliding, kinetic friction mu_k = ratio * mu_s opposes the
relative velocity, and the object sticks again when friction brings it to rest (the
relative velocity would reverse within a step). Integration: semi-implicit Euler at `rate`
Hz (>= 1 kHz). An object whose centroid leaves the tray disc has fallen off.

Vibration: the arm's structural vibration grows with the tray's speed. Normal (and
optionally tangential) vibration accelerations of amplitude A(|v|) = gain * g * |v|^p at a
few resonant frequencies modulate the contact; the model's own effective friction scale is
alpha_true(v) = 1 - peak * (A_z(v) / g + A_t(v) / (mu_s g)), with `peak` the largest
value the (unit-sum) waveform reaches.

Frames: tray-plane vectors are in the `tray` frame; world vectors in Pinocchio's world
(`base_link`). Units: m, s, m/s, m/s^2.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence

import numpy as np

from tray_transport.model.objects import TransportedObject
from tray_transport.physics.friction import STANDARD_GRAVITY
from tray_transport.physics.inertial import skew
from tray_transport.physics.tray_motion import TrayMotionSample

GRAVITY = np.array([0.0, 0.0, -STANDARD_GRAVITY])

_STOPPED = 1e-9  # m/s: relative speeds below this count as at rest


@dataclasses.dataclass(frozen=True)
class VibrationModel:
    """Tray vibration: amplitudes in units of g at 1 m/s, exponent p, tones in Hz."""

    normal_gain: float = 0.35  # A_z(1 m/s) / g
    tangential_gain: float = 0.0  # A_t(1 m/s) / g
    exponent: float = 1.5
    frequencies: tuple[float, ...] = (43.0,)  # Hz
    weights: tuple[float, ...] = (1.0,)  # relative amplitude of each tone (normalised to sum 1)
    phases: tuple[float, ...] = (0.0,)  # rad

    def __post_init__(self):
        if not (len(self.frequencies) == len(self.weights) == len(self.phases)):
            raise ValueError("vibration frequencies, weights and phases need one entry per tone")

    def with_random_phases(self, seed: int) -> VibrationModel:
        """The same vibration with tone phases drawn from the seed (one execution of many)."""
        rng = np.random.default_rng(seed)
        return dataclasses.replace(self, phases=tuple(rng.uniform(0.0, 2 * np.pi, len(self.frequencies))))

    def amplitudes(self, speed) -> tuple[np.ndarray, np.ndarray]:
        """(A_z, A_t) in m/s^2 at tray speeds (m/s)."""
        scale = STANDARD_GRAVITY * np.abs(np.asarray(speed, dtype=float)) ** self.exponent
        return self.normal_gain * scale, self.tangential_gain * scale

    def waveform(self, t) -> np.ndarray:
        """The unit waveform at times t (s): sum of tones with weights summing to 1."""
        t = np.asarray(t, dtype=float)
        weights = np.asarray(self.weights) / np.sum(self.weights)
        phase = 2 * np.pi * np.multiply.outer(t, self.frequencies) + np.asarray(self.phases)
        return np.sin(phase) @ weights

    @property
    def peak(self) -> float:
        """The largest value the waveform reaches (1 for a single tone), over a long window."""
        if len(self.frequencies) == 1:
            return 1.0
        return float(np.max(np.abs(self.waveform(np.arange(0.0, 20.0, 1e-4)))))

    def alpha_true(self, speed, mu_s: float) -> np.ndarray:
        """The effective friction scale of this model: mu_effective / mu_s at tray speeds (m/s)."""
        normal, tangential = self.amplitudes(speed)
        return 1.0 - self.peak * (normal / STANDARD_GRAVITY + tangential / (mu_s * STANDARD_GRAVITY))


NO_VIBRATION = VibrationModel(normal_gain=0.0, tangential_gain=0.0)


@dataclasses.dataclass
class ObjectTruth:
    """Ground truth of one object over an execution."""

    name: str
    slip_onsets: list[float]  # s, each stick -> slip transition
    sliding_intervals: list[tuple[float, float]]  # s
    times: np.ndarray  # (T,) s
    positions: np.ndarray  # (T, 2) m, centroid in the tray plane (tray frame)
    fell_off: bool
    fell_off_time: float | None

    @property
    def displacement(self) -> np.ndarray:
        """(T, 2) m, from the initial position, tray frame."""
        return self.positions - self.positions[0]

    @property
    def final_displacement_mm(self) -> float:
        return float(1e3 * np.linalg.norm(self.positions[-1] - self.positions[0]))


class TrayPhysics:
    """Integrates the objects on the tray along a sequence of tray motion samples."""

    def __init__(
        self,
        objects: Sequence[TransportedObject],
        tray_radius: float,
        vibration: VibrationModel = NO_VIBRATION,
        kinetic_ratio: float = 0.8,
        rate: float = 2000.0,
        history_rate: float | None = None,
    ):
        if rate < 1000.0:
            raise ValueError(f"the tray physics integrates at >= 1 kHz, got {rate} Hz")
        if not 0.0 < kinetic_ratio <= 1.0:
            raise ValueError(f"mu_k / mu_s must be in (0, 1], got {kinetic_ratio}")
        self.objects = list(objects)
        self.tray_radius, self.vibration, self.kinetic_ratio, self.rate = tray_radius, vibration, kinetic_ratio, rate
        m = len(self.objects)
        self.mu_s = np.array([o.mu_s for o in self.objects], dtype=float)
        self.mu_k = kinetic_ratio * self.mu_s
        self.height = np.array([o.centroid[2] for o in self.objects], dtype=float)
        self.position = np.array([o.centroid[:2] for o in self.objects], dtype=float).reshape(m, 2)
        self.velocity = np.zeros((m, 2))
        self.sliding = np.zeros(m, dtype=bool)
        self.fallen = np.zeros(m, dtype=bool)
        self.pressed = np.zeros(m)  # normal force per unit mass in the last step, m/s^2
        self._onsets: list[list[float]] = [[] for _ in range(m)]
        self._intervals: list[list[tuple[float, float]]] = [[] for _ in range(m)]
        self._slide_start = [None] * m
        self._fell_time: list[float | None] = [None] * m
        self._times: list[float] = []
        self._positions: list[np.ndarray] = []
        self._time: float | None = None
        # Positions are kept at every step, or at history_rate Hz (a long-running simulation).
        self._history_period = 0.0 if history_rate is None else 1.0 / history_rate

    # The contact -------------------------------------------------------------------------------
    def demand(self, motion: TrayMotionSample, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Per object: tangential demand (m, 2) in the tray frame and normal part (m,), m/s^2.

        Includes vibration at time t, driven by the tray origin's speed.
        """
        rotation = motion.rotation
        centroids = np.column_stack([self.position, self.height])
        r = centroids @ rotation.T  # (m, 3) world offsets of the centroids
        w, dw = motion.angular_velocity, motion.angular_acceleration
        relative_velocity = np.column_stack([self.velocity, np.zeros(len(self.objects))]) @ rotation.T
        # a + dw x r + w x (w x r) + 2 w x v_rel - g, for every centroid at once.
        spin, spin_rate = skew(w), skew(dw)
        specific = motion.acceleration - GRAVITY + r @ (spin_rate + spin @ spin).T + 2.0 * relative_velocity @ spin.T
        in_tray = specific @ rotation  # tray frame
        normal = in_tray[:, 2].copy()
        tangential = in_tray[:, :2].copy()
        normal_amp, tangential_amp = self.vibration.amplitudes(np.linalg.norm(motion.velocity))
        if normal_amp > 0.0 or tangential_amp > 0.0:
            wave = float(self.vibration.waveform(t))
            normal += normal_amp * wave
            tangential[:, 0] += tangential_amp * wave
        return tangential, normal

    def step(self, motion: TrayMotionSample, t: float) -> None:
        """Advance every object to time t (s) under the tray motion sampled at t."""
        if self._time is None:
            self._record(t)
            self._time = t
            return
        dt = t - self._time
        if dt <= 0.0:
            raise ValueError(f"tray physics times must increase, got {t} after {self._time}")
        tangential, normal = self.demand(motion, t)
        pressed = np.maximum(normal, 0.0)
        self.pressed = pressed  # per unit mass, m/s^2, of this step
        for j in range(len(self.objects)):
            if self.fallen[j]:
                continue
            demand = tangential[j]
            if not self.sliding[j]:
                if np.linalg.norm(demand) <= self.mu_s[j] * pressed[j]:
                    continue  # static friction holds the object
                self.sliding[j] = True
                self._onsets[j].append(t)
                self._slide_start[j] = t
                direction = -demand / max(np.linalg.norm(demand), 1e-12)  # it starts moving against the demand
            else:
                direction = self.velocity[j] / max(np.linalg.norm(self.velocity[j]), 1e-12)
            relative_acceleration = -demand - self.mu_k[j] * pressed[j] * direction
            new_velocity = self.velocity[j] + relative_acceleration * dt
            if np.dot(new_velocity, direction) <= 0.0 and np.linalg.norm(self.velocity[j]) > 0.0:
                # Friction stopped it within the step: at rest, and the stick test decides next step.
                self.position[j] += 0.5 * self.velocity[j] * dt
                self.velocity[j] = 0.0
                self.sliding[j] = False
                self._intervals[j].append((self._slide_start[j], t))
            else:
                self.position[j] += new_velocity * dt
                self.velocity[j] = new_velocity
            if np.linalg.norm(self.position[j]) > self.tray_radius:
                self.fallen[j] = True
                self._fell_time[j] = t
                if self.sliding[j]:
                    self._intervals[j].append((self._slide_start[j], t))
                self.sliding[j] = False
        self._time = t
        self._record(t)

    def _record(self, t: float) -> None:
        if self._times and t - self._times[-1] < self._history_period - 1e-12:
            return
        self._times.append(t)
        self._positions.append(self.position.copy())

    @property
    def slip_onsets(self) -> list[list[float]]:
        """Slip onset times (s) of each object so far."""
        return self._onsets

    def truth(self) -> list[ObjectTruth]:
        """Ground truth so far; an object still sliding has its interval closed at the last time."""
        times, positions = list(self._times), list(self._positions)
        if self._time is not None and times[-1] != self._time:  # the current state closes the record
            times.append(self._time)
            positions.append(self.position.copy())
        times, positions = np.array(times), np.array(positions)
        result = []
        for j, obj in enumerate(self.objects):
            intervals = list(self._intervals[j])
            if self.sliding[j]:
                intervals.append((self._slide_start[j], float(times[-1])))
            result.append(
                ObjectTruth(
                    name=obj.name,
                    slip_onsets=list(self._onsets[j]),
                    sliding_intervals=intervals,
                    times=times,
                    positions=positions[:, j, :],
                    fell_off=bool(self.fallen[j]),
                    fell_off_time=self._fell_time[j],
                )
            )
        return result


def simulate(physics: TrayPhysics, samples: Sequence[TrayMotionSample], times: Sequence[float]) -> list[ObjectTruth]:
    """Run the physics through motion samples at the given times (s); returns the ground truth."""
    for motion, t in zip(samples, times):
        physics.step(motion, float(t))
    return physics.truth()


def tilted_tray(theta: float) -> TrayMotionSample:
    """A tray held still, tilted by theta (rad) about its x axis."""
    c, s = math.cos(theta), math.sin(theta)
    rotation = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    zero = np.zeros(3)
    return TrayMotionSample(rotation, zero, zero, zero, zero)


def physics_tilt_slides(obj: TransportedObject, tray_radius: float, hold: float = 0.2) -> Callable[[float], bool]:
    """slides_at(theta) for physics.tilt.measure_static_friction, judged by this physics.

    Holds the tray still at theta for `hold` s and says whether the object moved.
    """

    def slides_at(theta: float) -> bool:
        physics = TrayPhysics([obj], tray_radius, rate=2000.0)
        times = np.arange(0.0, hold, 1.0 / physics.rate)
        truth = simulate(physics, [tilted_tray(theta)] * len(times), times)[0]
        return truth.final_displacement_mm > 1e-6

    return slides_at
