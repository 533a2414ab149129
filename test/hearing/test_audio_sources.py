"""Audio sources: re-chunking, file replay on a given clock, and a real PortAudio capture of PulseAudio."""

import os
import shutil
import subprocess
import time
from pathlib import Path
from types import SimpleNamespace
from typing import Self

import numpy as np
import pytest
import soundfile

from tray_transport.hearing.sources import (
    AudioBlock,
    DeviceSource,
    FileSource,
    Rechunker,
    check_chunk_frames,
    frames_to_ns,
)

RATE = 44100
T0_NS = 1_700_000_000_123_456_789
LEAD_IN = 4410  # frames of silence before a played signal


class PulseNullSink:
    """A PulseAudio daemon of the test's own (temp dir, null sink); clients reach it through `client_env`."""

    SINK = "tray_test_sink"

    def __init__(self, directory: Path):
        self.directory = Path(directory)
        self.socket = self.directory / "native"
        self.client_env = {
            "PULSE_SERVER": f"unix:{self.socket}",
            "PULSE_SINK": self.SINK,
            "PULSE_SOURCE": self.SINK + ".monitor",
        }
        self.process = None

    def __enter__(self) -> Self:
        for tool in ("pulseaudio", "paplay", "pactl"):
            if shutil.which(tool) is None:
                pytest.fail(f"{tool} is missing: run scripts/setup.sh (Debian packages pulseaudio, pulseaudio-utils)")
        config = self.directory / "default.pa"
        config.write_text(
            f"load-module module-native-protocol-unix auth-anonymous=1 socket={self.socket}\n"
            f"load-module module-null-sink sink_name={self.SINK} rate={RATE} channels=1\n"
        )
        env = dict(
            os.environ,
            HOME=str(self.directory),
            XDG_RUNTIME_DIR=str(self.directory),
            PULSE_RUNTIME_PATH=str(self.directory / "runtime"),
        )
        self.process = subprocess.Popen(
            [
                "pulseaudio",
                "-n",
                "-F",
                str(config),
                "--daemonize=no",
                "--exit-idle-time=-1",
                "--use-pid-file=no",
                "--realtime=no",
                "--high-priority=no",
                "--log-target=stderr",
            ],
            env=env,
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
        deadline = time.monotonic() + 10
        while subprocess.run(["pactl", "info"], check=False, env=self.env(), capture_output=True).returncode != 0:
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.__exit__()
                pytest.fail("PulseAudio did not start: " + (self.process.stderr.read() if self.process.stderr else ""))
            time.sleep(0.05)
        return self

    def env(self) -> dict[str, str]:
        return dict(os.environ, **self.client_env)

    def play(self, path: Path) -> None:
        subprocess.run(
            ["paplay", f"--device={self.SINK}", "--latency-msec=20", str(path)], env=self.env(), check=True, timeout=20
        )

    def __exit__(self, *exc) -> None:
        if self.process is not None and self.process.poll() is None:
            self.process.terminate()
            try:
                self.process.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.process.kill()
                self.process.wait()


def require_portaudio_devices() -> None:
    """Skip where PortAudio finds no device at all, PulseAudio running (the device list is re-scanned)."""
    import sounddevice

    sounddevice._terminate()  # PortAudio lists devices when initialised: the maintainers' re-scan
    sounddevice._initialize()
    if not sounddevice.query_devices():
        pytest.skip("PortAudio finds no sound device at all on this machine, not even PulseAudio's")


def known_signal(seconds_tone: float = 0.5, seconds_noise: float = 0.5) -> np.ndarray:
    """int16: a 997 Hz tone at half scale, then seeded white noise at a quarter scale."""
    t = np.arange(int(seconds_tone * RATE)) / RATE
    tone = 0.5 * np.sin(2 * np.pi * 997.0 * t)
    noise = np.random.default_rng(7).uniform(-0.25, 0.25, int(seconds_noise * RATE))
    return np.round(np.concatenate([tone, noise]) * 32767).astype(np.int16)


@pytest.fixture(scope="module")
def pulse(tmp_path_factory):
    with PulseNullSink(tmp_path_factory.mktemp("pulse")) as server:
        saved = {key: os.environ.get(key) for key in server.client_env}
        os.environ.update(server.client_env)  # PortAudio's ALSA 'pulse' device in this process
        require_portaudio_devices()
        yield server
        for key, value in saved.items():
            if value is None:
                os.environ.pop(key, None)
            else:
                os.environ[key] = value


# Re-chunking -----------------------------------------------------------------------------------
def stream_blocks(sizes, start_index=0, channels=1, seed=0):
    rng = np.random.default_rng(seed)
    index, blocks = start_index, []
    for size in sizes:
        samples = rng.uniform(-1, 1, (size, channels)).astype(np.float32)
        blocks.append(AudioBlock(samples, RATE, index, T0_NS + frames_to_ns(index, RATE)))
        index += size
    return blocks


def test_rechunker_cuts_gapless_chunks_stamped_at_their_first_frame():
    blocks = stream_blocks([700, 300, 1500, 100, 2400, 900, 1], channels=2)
    rechunker = Rechunker(1024)
    chunks = [c for b in blocks for c in rechunker.push(b)]
    total = sum(b.frames for b in blocks)
    assert [c.frames for c in chunks] == [1024] * (total // 1024)
    assert [c.first_sample_index for c in chunks] == [1024 * i for i in range(len(chunks))]
    for chunk in chunks:  # the stamp of frame i is T0 + i / rate (to rounding, 1 ns)
        assert abs(chunk.stamp_ns - (T0_NS + frames_to_ns(chunk.first_sample_index, RATE))) <= 1
    np.testing.assert_array_equal(
        np.concatenate([c.samples for c in chunks]), np.concatenate([b.samples for b in blocks])[: 1024 * len(chunks)]
    )
    assert rechunker.dropped_frames == 0 and rechunker.restarts == 0


def test_rechunker_counts_a_gap_as_dropped_frames_and_ends_the_chunk_there():
    first = stream_blocks([1024, 1024, 500])
    after_gap = stream_blocks([1024, 1024], start_index=2548 + 777, seed=1)
    rechunker = Rechunker(1024)
    chunks = [c for b in first + after_gap for c in rechunker.push(b)]
    assert rechunker.dropped_frames == 777
    assert [(c.first_sample_index, c.frames) for c in chunks] == [
        (0, 1024),
        (1024, 1024),
        (2048, 500),
        (3325, 1024),
        (4349, 1024),
    ]
    assert chunks[3].stamp_ns == after_gap[0].stamp_ns
    np.testing.assert_array_equal(chunks[2].samples, first[2].samples)
    rechunker.push(stream_blocks([1024])[0])  # index 0 again: the stream restarted
    assert rechunker.restarts == 1 and rechunker.dropped_frames == 777


@pytest.mark.parametrize("frames", [0, 511, 2049])
def test_chunk_sizes_outside_512_to_2048_are_refused(frames):
    with pytest.raises(ValueError, match=r"\[512, 2048\]"):
        check_chunk_frames(frames)
    with pytest.raises(ValueError):
        Rechunker(frames)


# File replay -----------------------------------------------------------------------------------
def test_file_source_releases_blocks_at_real_speed_with_exact_samples(tmp_path):
    samples = np.random.default_rng(3).integers(-32768, 32767, (int(0.1 * RATE), 2), dtype=np.int16)
    path = tmp_path / "stereo.wav"
    soundfile.write(path, samples, RATE, subtype="PCM_16")
    source = FileSource(path, 1024, T0_NS)
    assert (source.sample_rate, source.channels) == (RATE, 2)
    assert source.take(T0_NS + frames_to_ns(1023, RATE)) == []  # the first block is not captured yet
    first = source.take(T0_NS + frames_to_ns(1024, RATE))
    assert [(b.first_sample_index, b.stamp_ns) for b in first] == [(0, T0_NS)]
    rest = source.take(T0_NS + 10**9)
    blocks = first + rest
    assert source.finished and [b.frames for b in blocks] == [1024] * 4 + [len(samples) - 4096]
    for block in blocks:
        assert block.stamp_ns == T0_NS + frames_to_ns(block.first_sample_index, RATE)
    np.testing.assert_array_equal(np.concatenate([b.samples for b in blocks]), samples / 32768.0)


def test_file_source_loops_without_a_gap(tmp_path):
    samples = np.arange(1500, dtype=np.float32) / 2000.0
    path = tmp_path / "ramp.flac"
    soundfile.write(path, samples, RATE, subtype="PCM_24")
    source = FileSource(path, 1024, T0_NS, loop=True)
    blocks = source.take(T0_NS + frames_to_ns(5 * 1024, RATE))
    assert [b.first_sample_index for b in blocks] == [0, 1024, 2048, 3072, 4096] and not source.finished
    played = np.concatenate([b.samples[:, 0] for b in blocks])
    expected = np.tile(np.round(samples * 2**23) / 2**23, 4)[: 5 * 1024]
    np.testing.assert_allclose(played, expected, atol=1e-7)


def test_file_source_without_a_start_time_starts_at_its_first_take(tmp_path):
    path = tmp_path / "mono.wav"
    soundfile.write(path, np.zeros(4096, np.int16), RATE, subtype="PCM_16")
    source = FileSource(path, 1024)
    late = T0_NS + 10**9  # however long after its creation the first take comes, it releases nothing
    assert source.take(late) == []
    blocks = source.take(late + frames_to_ns(2048, RATE))
    assert [(b.first_sample_index, b.stamp_ns) for b in blocks] == [(0, late), (1024, late + frames_to_ns(1024, RATE))]


def test_file_source_refuses_a_file_it_cannot_read(tmp_path):
    (tmp_path / "junk.wav").write_bytes(b"not audio")
    with pytest.raises(ValueError, match="cannot read audio file"):
        FileSource(tmp_path / "junk.wav", 1024, 0)
    with pytest.raises(ValueError, match="cannot read audio file"):
        FileSource(tmp_path / "missing.wav", 1024, 0)


# A real device: PortAudio capturing PulseAudio's null-sink monitor ------------------------------
def test_device_source_captures_the_played_signal_with_adc_stamps(pulse, tmp_path):
    signal = known_signal()
    path = tmp_path / "known.wav"
    # PulseAudio's monitor misses the first ~10 ms of a stream that joins a running sink: lead in with silence
    soundfile.write(path, np.concatenate([np.zeros(LEAD_IN, np.int16), signal]), RATE, subtype="PCM_16")
    arrivals = []
    source = DeviceSource("pulse", RATE, 1, 1024, time.time_ns, on_block=lambda: arrivals.append(time.time_ns()))
    assert abs(source.clock_offset_ns) < 1_000_000  # stream.time is CLOCK_REALTIME here, as time.time_ns
    source.start()
    deadline = time.monotonic() + 5
    while len(arrivals) < 20 and time.monotonic() < deadline:  # PulseAudio's capture takes ~0.5 s to start
        time.sleep(0.01)
    played_from = time.time_ns()
    pulse.play(path)
    played_until = time.time_ns()
    handed_over = len(arrivals)  # the stream lags by up to ~0.6 s: capture 1.5 s more
    while len(arrivals) < handed_over + 1.5 * RATE / 1024 and time.monotonic() < deadline + 15:
        time.sleep(0.01)
    source.stop()
    blocks = source.take()
    assert len(arrivals) == len(blocks) > len(signal) / 1024

    # Samples: the played int16 signal, exactly, somewhere in the capture
    captured = np.concatenate([b.samples[:, 0] for b in blocks])
    reference = signal / 32768.0
    correlation = np.correlate(captured, reference, mode="valid")
    start = int(np.argmax(correlation))
    np.testing.assert_allclose(captured[start : start + len(signal)], reference, atol=1.5 / 32768)
    tone = captured[start : start + RATE // 2]
    spectrum = np.abs(np.fft.rfft(tone * np.hanning(len(tone))))
    assert abs(np.argmax(spectrum) * RATE / len(tone) - 997.0) <= RATE / len(tone)
    assert np.sqrt(np.mean(tone**2)) == pytest.approx(0.5 / np.sqrt(2), rel=1e-3)

    # Timing: indices gapless, stamps advancing by frames/rate, ADC times on the ROS (here system) clock
    indices = [b.first_sample_index for b in blocks]
    assert indices == [1024 * i for i in range(len(blocks))]
    steps = np.diff([b.stamp_ns for b in blocks]) * 1e-9
    print(f"stamp steps: {np.abs(steps - 1024 / RATE).max() * 1e6:.0f} us at most from 1024/44100 s")
    assert np.abs(steps - 1024 / RATE).max() <= 0.005 * 1024 / RATE + 1e-9  # the slew limit
    # Stamps are never later than the block's hand-over (to PulseAudio's scatter of a block), and the
    # signal is stamped before paplay could have finished playing it. The ADC times through PulseAudio's
    # ALSA plugin are only as good as the delay it reports: on an idle machine the signal was stamped
    # 0.17 s after paplay started; with others' tests running, 0.5 s before (a null sink has no ADC).
    latency = (np.array(arrivals) - [b.stamp_ns + frames_to_ns(b.frames, RATE) for b in blocks]) * 1e-9
    onset_block = next(b for b in blocks if b.first_sample_index + b.frames > start)
    onset_ns = onset_block.stamp_ns + frames_to_ns(start - onset_block.first_sample_index, RATE)
    print(
        f"hand-over after the last frame's stamp: min {latency.min() * 1e3:.1f} ms, median "
        f"{np.median(latency) * 1e3:.1f} ms, max {latency.max() * 1e3:.1f} ms; signal stamped "
        f"{(onset_ns - played_from) * 1e-6:.1f} ms after paplay started"
    )
    assert latency.min() > -1024 / RATE and np.median(latency) < 1.0
    assert onset_ns < played_until - frames_to_ns(len(signal), RATE) + 50_000_000
    assert source.overruns == 0 and source.dropped_frames == 0


def test_device_source_counts_overflows_and_skips_the_lost_frames(pulse):
    source = DeviceSource("pulse", RATE, 1, 1024, lambda: T0_NS)  # not started: its callback is driven here
    stream_time = T0_NS * 1e-9 - source.clock_offset_ns * 1e-9
    ok, overflow = SimpleNamespace(input_overflow=False), SimpleNamespace(input_overflow=True)
    block = np.zeros((1024, 1), dtype=np.float32)
    for i in range(5):
        source._callback(block, 1024, SimpleNamespace(inputBufferAdcTime=stream_time + i * 1024 / RATE), ok)
    # the next block arrives 3000 frames late, flagged as an overflow
    source._callback(block, 1024, SimpleNamespace(inputBufferAdcTime=stream_time + (5 * 1024 + 3000) / RATE), overflow)
    blocks = source.take()
    assert source.overruns == 1 and source.dropped_frames == 3000
    assert [b.first_sample_index for b in blocks] == [0, 1024, 2048, 3072, 4096, 8120]
    for block in blocks:  # on the line through the first ADC time (to float64 seconds since 1970, 0.24 us)
        assert abs(block.stamp_ns - frames_to_ns(block.first_sample_index, RATE) - T0_NS) < 1000
    source.stop()


def test_an_unknown_device_is_refused_with_the_list_of_inputs(pulse):
    with pytest.raises(ValueError, match="input devices: .*pulse"):
        DeviceSource("no such microphone", RATE, 1, 1024, time.time_ns)
