"""The simulated workcell end to end without ROS: a planned motion, the physics, the audio."""

import numpy as np
import pytest

from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot, level_tray_pose
from tray_transport.planning import TransportPlanner, TransportProblem
from tray_transport.sim.mock_arm import MockArm
from tray_transport.sim.tray_physics import VibrationModel
from tray_transport.sim.workcell import MAX_STEPS_PER_ADVANCE, WorkcellSimulation

CUBE = TransportedObject("cube", (0.0, 0.0, 0.025), 0.21, 0.1, "PLA")


@pytest.fixture(scope="module")
def setting():
    robot = TrayRobot()
    q_start = robot.ik_tray_nearest(level_tray_pose((0.75, 0.30, 0.20)), seed=[0.55, -2.75, -1.07, -0.88, -1.57, -2.1])
    q_goal = robot.ik_tray_nearest(level_tray_pose((0.15, 0.80, 0.20)), seed=q_start)
    fast = TransportPlanner(robot).plan(TransportProblem(q_start, q_goal, [CUBE], None))  # 'none': the cube slides
    return robot, q_start, fast.trajectory(robot.joint_names)


def execute(robot, q_start, trajectory, objects, seed=5):
    arm = MockArm(robot.joint_names, q_start)
    workcell = WorkcellSimulation(robot, arm, 0.0, vibration=VibrationModel(), seed=seed)
    workcell.set_objects(objects)
    arm.submit(trajectory, start_time=0.1, now=0.0)
    chunks = []
    for t in np.arange(0.002, trajectory.duration + 0.4, 0.002):  # the controller's 500 Hz
        arm.report(float(t))
        chunks += workcell.pop_chunks(1024)
    return workcell, chunks


def band_energy(samples, low=2000, high=11000, fs=44100):
    spectrum = np.fft.rfft(samples.astype(float) / 32767)
    frequency = np.fft.rfftfreq(len(samples), 1 / fs)
    band = (frequency >= low) & (frequency <= high)
    return float(np.sum(np.abs(spectrum[band]) ** 2) / len(samples))


def test_unconstrained_motion_slides_the_cube_and_the_slip_is_heard(setting):
    robot, q_start, trajectory = setting
    workcell, chunks = execute(robot, q_start, trajectory, [CUBE])
    _, free_chunks = execute(robot, q_start, trajectory, [])
    truth = workcell.truth()[0]
    assert truth.slip_onsets and truth.final_displacement_mm > 5.0
    indices = [c.first_sample_index for c in chunks]
    assert indices == list(range(0, 1024 * len(chunks), 1024))  # no gaps
    audio = np.concatenate([c.samples for c in chunks])
    free = np.concatenate([c.samples for c in free_chunks])
    times = np.arange(len(audio)) / 44100
    sliding = np.zeros(len(audio), dtype=bool)
    near_slip = np.zeros(len(audio), dtype=bool)  # with the click that rings on after an arrest
    for start, end in truth.sliding_intervals:
        sliding |= (times >= start) & (times <= end)
        near_slip |= (times >= start - 0.005) & (times <= end + 0.04)
    assert sliding.any() and (~near_slip).any()
    assert band_energy(audio[sliding]) > 10 * band_energy(audio[~near_slip])
    # Outside the slips (and before the first one) the object execution sounds like the object-free one.
    before = times < truth.slip_onsets[0] - 0.01
    assert np.array_equal(audio[before], free[: len(audio)][before])
    assert band_energy(free[: len(audio)][sliding]) < 0.2 * band_energy(audio[sliding])


def test_object_at_rest_on_a_still_arm_stays_put_and_quiet(setting):
    robot, q_start, _ = setting
    arm = MockArm(robot.joint_names, q_start)
    workcell = WorkcellSimulation(robot, arm, 0.0, seed=1)
    workcell.set_objects([CUBE])
    for t in np.arange(0.002, 0.5, 0.002):
        arm.report(float(t))
    truth = workcell.truth()[0]
    assert truth.slip_onsets == [] and truth.final_displacement_mm == 0.0
    audio = np.concatenate([c.samples for c in workcell.pop_chunks(1024)]).astype(float) / 32767
    assert 20 * np.log10(np.sqrt(np.mean(audio**2))) < -65.0


def test_a_long_gap_between_states_is_crossed_in_bounded_work(setting):
    """A driver starved for 30 s reports its next state 30 s on: the physics crosses the gap in at most
    MAX_STEPS_PER_ADVANCE steps (at the full 2 kHz it would be 60,000, and the next cycle's gap longer still),
    reaches the reported time, and says so; the ordinary 2 ms states are stepped at the full rate."""
    robot, q_start, _ = setting
    arm = MockArm(robot.joint_names, q_start)
    workcell = WorkcellSimulation(robot, arm, 0.0, seed=1)
    workcell.set_objects([CUBE])
    steps = []
    step = workcell.physics.step
    workcell.physics.step = lambda motion, t: (steps.append(t), step(motion, t))
    arm.report(0.002)
    assert len(steps) == 4 and workcell.coarse_advances == 0  # 2 ms at 2 kHz
    arm.report(30.002)
    assert len(steps) - 4 == MAX_STEPS_PER_ADVANCE and steps[-1] == pytest.approx(30.002)
    assert workcell.coarse_advances == 1
    assert workcell.truth()[0].final_displacement_mm == 0.0  # at rest it stays at rest, coarse steps or not
