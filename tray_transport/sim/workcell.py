"""The simulated workcell: the mock arm's executed motion drives the tray physics and the
contact microphone, in step.

`WorkcellSimulation` observes the MockArm: at every reported state it sub-steps the tray
physics at `physics_rate` along the executed motion (MockArm.sample_at), collects what drives
the microphone (tray speed and jerk, the fastest joint's speed, sum N |v_slip|^0.75, clicks at
slip onsets and arrests), and renders the audio up to the reported time, to be taken in
whole chunks. Times are seconds
on the driver's clock; audio sample k is at time `audio_start + k / sample_rate`.

A gap between two reported states of more than MAX_STEPS_PER_ADVANCE physics steps (the
driver's process was starved of CPU) is crossed in that many longer steps, counted in
`coarse_advances`: stepping it at the full rate would take the next cycle longer still, and a
starved driver would fall further behind at every cycle and never answer again.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence

import numpy as np

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.physics.tray_motion import robot_tray_motion
from tray_transport.sim.contact_mic import ContactMic, ContactMicConfig, MicDrive
from tray_transport.sim.mock_arm import MockArm
from tray_transport.sim.tray_physics import NO_VIBRATION, ObjectTruth, TrayPhysics, VibrationModel

MAX_STEPS_PER_ADVANCE = 200  # 0.1 s of physics at 2 kHz per reported state, at most


@dataclasses.dataclass
class AudioBlock:
    first_sample_index: int  # since the simulation's audio start
    stamp: float  # s, time of the first sample on the driver's clock
    samples: np.ndarray  # int16


class WorkcellSimulation:
    def __init__(
        self,
        robot: TrayRobot,
        arm: MockArm,
        start_time: float,
        vibration: VibrationModel = NO_VIBRATION,
        kinetic_ratio: float = 0.8,
        physics_rate: float = 2000.0,
        mic_config: ContactMicConfig = ContactMicConfig(),
        seed: int = 0,
        history_rate: float | None = None,
        render_block: int = 512,
    ):
        self.robot, self.arm = robot, arm
        self.vibration, self.kinetic_ratio, self.physics_rate = vibration, kinetic_ratio, physics_rate
        self.history_rate = history_rate
        self.render_block = render_block  # audio is rendered once this many samples are due
        self.mic = ContactMic(mic_config, seed)
        self.sample_rate = mic_config.sample_rate
        self.audio_start = start_time
        self._time = start_time
        self._drive_times = [start_time]
        self._drive = [np.zeros(4)]  # tray speed, jerk, joint speed, friction drive
        self._last_acceleration = None
        self._pending = np.zeros(0, dtype=np.int16)  # rendered, not yet taken
        self._pending_index = 0  # sample index of _pending[0]
        self.physics: TrayPhysics | None = None
        self.coarse_advances = 0  # gaps crossed in longer physics steps than 1 / physics_rate
        self.objects: list[TransportedObject] = []
        self.set_objects([])
        arm.add_observer(self._on_state)

    def set_objects(self, objects: Sequence[TransportedObject]) -> None:
        """Place objects on the tray (at their centroids, at rest); [] clears the tray."""
        self.objects = list(objects)
        self.physics = TrayPhysics(
            self.objects,
            self.robot.tray_radius,
            self.vibration,
            self.kinetic_ratio,
            self.physics_rate,
            self.history_rate,
        )
        self.physics.step(robot_tray_motion(self.robot, *self.arm.sample_at(self._time)), self._time)

    def truth(self) -> list[ObjectTruth]:
        return self.physics.truth()

    def _on_state(self, t: float, q, qd, qdd) -> None:
        self.advance(t)

    def pop_chunks(self, frames: int) -> list[AudioBlock]:
        """The rendered audio in whole chunks of `frames` samples, oldest first."""
        chunks = []
        while len(self._pending) >= frames:
            index = self._pending_index
            chunks.append(AudioBlock(index, self.audio_start + index / self.sample_rate, self._pending[:frames].copy()))
            self._pending = self._pending[frames:]
            self._pending_index += frames
        return chunks

    def advance(self, t: float) -> None:
        """Run physics and microphone up to t (s); the audio waits for pop_chunks."""
        if t <= self._time:
            return
        steps = max(1, int(math.ceil((t - self._time) * self.physics_rate - 1e-9)))
        if steps > MAX_STEPS_PER_ADVANCE:
            steps = MAX_STEPS_PER_ADVANCE
            self.coarse_advances += 1
        masses = np.array([o.mass for o in self.objects])
        for k in range(1, steps + 1):
            tau = self._time + (t - self._time) * k / steps
            q, qd, qdd = self.arm.sample_at(tau)
            motion = robot_tray_motion(self.robot, q, qd, qdd)
            was_sliding = self.physics.sliding.copy()
            self.physics.step(motion, tau)
            pressed = masses * self.physics.pressed  # N
            started = self.physics.sliding & ~was_sliding
            stopped = was_sliding & ~self.physics.sliding
            for j in np.flatnonzero(started | stopped):
                self.mic.add_burst(int(round((tau - self.audio_start) * self.sample_rate)), float(pressed[j]))
            speeds = np.linalg.norm(self.physics.velocity, axis=1)
            friction = float(np.sum(pressed * speeds**self.mic.config.slip_exponent * self.physics.sliding))
            acceleration = motion.acceleration
            jerk = 0.0
            if self._last_acceleration is not None:
                jerk = float(np.linalg.norm(acceleration - self._last_acceleration) * steps / (t - self._time))
            self._last_acceleration = acceleration
            self._drive_times.append(tau)
            self._drive.append(np.array([np.linalg.norm(motion.velocity), jerk, np.abs(qd).max(), friction]))
        self._time = t
        self._render_until(t)

    def _render_until(self, t: float) -> None:
        first = self.mic.samples_rendered
        last = int(math.floor((t - self.audio_start) * self.sample_rate))
        if last - first < self.render_block:  # render in blocks: per-call filter overhead dominates
            return
        sample_times = self.audio_start + np.arange(first, last) / self.sample_rate
        times = np.array(self._drive_times)
        drive = np.array(self._drive)
        values = [np.interp(sample_times, times, drive[:, i]) for i in range(4)]
        samples = self.mic.render(MicDrive(*values))
        # Keep only the drive history the next block can still need.
        keep = max(0, int(np.searchsorted(times, sample_times[-1])) - 1)
        self._drive_times, self._drive = self._drive_times[keep:], self._drive[keep:]
        self._pending = np.concatenate([self._pending, samples])


@dataclasses.dataclass
class Trial:
    """One simulated execution, audio aligned to the motion start (t = 0)."""

    audio: np.ndarray  # int16 samples
    audio_start: float  # s, time of audio[0] relative to the motion start (negative: before)
    sample_rate: int
    truth: list[ObjectTruth]  # times relative to the motion start


def run_trial(
    robot: TrayRobot,
    trajectory,
    q_start,
    objects: Sequence[TransportedObject],
    seed: int,
    vibration: VibrationModel = NO_VIBRATION,
    lead: float = 0.2,
    tail: float = 0.3,
    mic_config: ContactMicConfig = ContactMicConfig(),
) -> Trial:
    """Execute a joint trajectory on the simulated workcell without ROS, at the controller's 500 Hz.

    The arm rests `lead` s before the motion and `tail` s after it; times in the result are
    relative to the motion start. The seed draws the microphone's noise and the phases of
    the tray's vibration.
    """
    arm = MockArm(robot.joint_names, q_start)
    workcell = WorkcellSimulation(
        robot, arm, 0.0, vibration=vibration.with_random_phases(seed), mic_config=mic_config, seed=seed
    )
    workcell.set_objects(objects)
    arm.submit(trajectory, start_time=lead, now=0.0)
    chunks = []
    for t in np.arange(0.002, lead + trajectory.duration + tail, 0.002):
        arm.report(float(t))
        chunks += workcell.pop_chunks(1024)
    truth = [
        dataclasses.replace(
            item,
            slip_onsets=[t - lead for t in item.slip_onsets],
            sliding_intervals=[(a - lead, b - lead) for a, b in item.sliding_intervals],
            times=item.times - lead,
            fell_off_time=None if item.fell_off_time is None else item.fell_off_time - lead,
        )
        for item in workcell.truth()
    ]
    audio = np.concatenate([c.samples for c in chunks]) if chunks else np.zeros(0, dtype=np.int16)
    return Trial(audio, -lead, workcell.sample_rate, truth)
