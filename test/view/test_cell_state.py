"""The view's reductions against independent computations: the stick figure's ends are the kinematics'
base and tool0, the spectrogram puts a tone in its row and a gap as silence, and the margin of a tray at
rest is mu_s g (level tray: the normal acceleration is g, no tangential one)."""

import numpy as np
import pytest
from scipy.signal import stft

from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.objects import TransportedObject
from tray_transport.model.robot import TrayRobot
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.physics.friction import FrictionModel, SampledFrictionScale
from tray_transport.view.cell_state import ROW_BINS, ArmSkeleton, JointsFromTf, SpectrogramStrip, margin_over_time

FS = 44100


@pytest.fixture(scope="module")
def robot():
    return TrayRobot()


def test_the_skeleton_runs_from_the_base_to_tool0(robot):
    rng = np.random.default_rng(3)
    skeleton = ArmSkeleton(robot)
    for q in [PAPER_START_POSITIONS, *rng.uniform(-2.0, 2.0, (5, 6))]:
        origins = skeleton.origins(q)
        np.testing.assert_allclose(origins[0], 0.0, atol=1e-12)
        np.testing.assert_allclose(origins[-1], robot.tool0_pose(q)[:3, 3], atol=1e-9)
        # The shoulder sits d1 above the base whatever the joints (UR5e: 0.1625 m), and the
        # upper arm and forearm keep their lengths a2, a3.
        assert origins[1][2] == pytest.approx(robot.config.dh.d[0], abs=1e-9)
        assert np.linalg.norm(origins[3] - origins[2]) == pytest.approx(abs(robot.config.dh.a[1]), abs=1e-9)


def test_a_tone_lights_its_row_and_a_gap_stays_dark():
    strip = SpectrogramStrip(FS, seconds=2.0)
    t = np.arange(FS) / FS
    noise = 1e-3 * np.random.default_rng(0).standard_normal(FS)
    strip.add(0, noise + np.sin(2 * np.pi * 5000.0 * t))  # the first second: a 5 kHz tone
    strip.add(int(1.5 * FS), noise[: FS // 2])  # 1.0-1.5 s never arrives
    image = strip.image().astype(float).sum(axis=2)
    columns = image.shape[1]
    row_hz = FS / strip.window * ROW_BINS
    tone_row = image.shape[0] - 1 - int(5000.0 // row_hz)  # the lowest frequency is the bottom row
    first_second = image[:, : columns // 2 - 1]
    assert np.all(np.argmax(first_second, axis=0) == tone_row)
    gap = image[:, columns // 2 + 1 : 3 * columns // 4 - 1]
    assert gap.max() <= image.min() + 1e-9, "the missing samples are not silence"
    assert strip.column_of(0) == 0.0 and strip.column_of(2 * FS - 1) == pytest.approx(columns - 1, abs=1)
    assert strip.column_of(2 * FS) is None
    strip.add(int(4.5 * FS), noise[:10])  # 2.5 s later: the strip has moved on, the tone is gone
    assert strip.column_of(0) is None
    assert strip.image().shape == (image.shape[0], columns, 3)


def test_the_margin_of_a_tray_at_rest_is_mu_s_g_and_the_model_scales_it(robot):
    at_rest = JointTrajectoryData(
        tuple(robot.joint_names), np.array([0.0, 1.0]), np.array([PAPER_START_POSITIONS, PAPER_START_POSITIONS])
    )
    objects = [TransportedObject("cube", (0.0, 0.0, 0.025), 0.21), TransportedObject("mug", (0.05, 0.0, 0.05), 0.5)]
    times, margins = margin_over_time(robot, at_rest, objects, FrictionModel.coulomb(), rate=10.0)
    np.testing.assert_allclose(times, np.linspace(0.0, 1.0, 11))
    np.testing.assert_allclose(margins, 0.21 * 9.81, rtol=1e-6)  # the smaller mu_s of the two
    half = FrictionModel.learned("half", SampledFrictionScale([0.0, 2.0], [0.5, 0.5]), 1)
    _, scaled = margin_over_time(robot, at_rest, objects, half, rate=10.0)
    np.testing.assert_allclose(scaled, 0.5 * 0.21 * 9.81, rtol=1e-6)
    _, none = margin_over_time(robot, at_rest, [], half)
    assert np.all(np.isnan(none))


def test_the_strip_drawn_chunk_by_chunk_is_scipys_spectrogram_of_the_stream():
    """Chunks of random sizes with a gap, one sent late, images taken in between: the strip's levels are
    those scipy's STFT gives for what was sent (the rest silence) over the strip's aligned columns."""
    strip = SpectrogramStrip(FS, seconds=1.0)
    rng = np.random.default_rng(3)
    total = int(2.2 * FS)
    stream = (rng.standard_normal(total) * np.linspace(0.01, 1.0, total)).astype(np.float32)
    sent = np.zeros(total, dtype=np.float32)
    chunks, index = [], 0
    while index < total:
        size = int(rng.integers(300, 5000))
        chunks.append((index, min(index + size, total)))
        index += size
    never = {i for i, (start, _) in enumerate(chunks) if 1.2 * FS <= start < 1.4 * FS}
    late = next(i for i, (start, _) in enumerate(chunks) if start >= 1.6 * FS)
    for i in [i for i in range(len(chunks)) if i not in never and i != late] + [late]:
        start, stop = chunks[i]
        strip.add(start, stream[start:stop])
        sent[start:stop] = stream[start:stop]
        if rng.random() < 0.2:
            strip.image()  # the levels of unchanged columns are kept between images
    end = strip.end_index
    first = (end - 1) // strip.window - strip.columns + 1
    segment = np.zeros(strip.columns * strip.window, dtype=np.float32)  # the strip's columns, silence after end
    lo = max(0, first * strip.window)
    segment[lo - first * strip.window : end - first * strip.window] = sent[lo:end]
    _, _, spectrum = stft(segment, fs=FS, nperseg=strip.window, noverlap=0, boundary=None, padded=False)
    power = np.abs(spectrum[: strip.bins]) ** 2
    expected = 10.0 * np.log10(power.reshape(-1, ROW_BINS, power.shape[1]).mean(axis=1) + 1e-20)
    np.testing.assert_allclose(strip.levels(), expected, atol=1e-3)


def test_joint_positions_read_off_the_drivers_tf_are_the_joint_states(robot):
    """The moving transforms the driver publishes on /tf (LinkTransforms.moving) give back the joint
    positions they were made from, across each joint's whole range (the angle wraps to (-pi, pi])."""
    from tray_transport.model.link_transforms import LinkTransforms

    tree, reader = LinkTransforms(robot.model), JointsFromTf(robot)
    rng = np.random.default_rng(8)
    for q in rng.uniform(-np.pi, np.pi, (20, 6)):
        rotations = {t.child: t.matrix[:3, :3] for t in tree.moving(q)}
        np.testing.assert_allclose(reader.positions(rotations), q, atol=1e-9)
    del rotations[reader.links[2]]
    assert reader.positions(rotations) is None
