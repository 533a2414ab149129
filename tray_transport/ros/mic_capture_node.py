"""mic_capture_node: the contact microphone on audio/contact_mic, from a sound device, a file or the simulator.

Publishes tray_transport_interfaces/AudioChunk (float32 frames, interleaved; header.stamp = ROS
time of the chunk's first frame; first_sample_index counted from capture start, so a gap
shows as a jump) with sensor-data QoS, or reliable with `reliable: true`. `source` selects:

- `device`: a PortAudio input (sounddevice) by name or index, stamped by PortAudio's ADC time
  mapped to the ROS clock (offset between the stream's time base and the ROS clock measured
  every `clock_sync_period`; see tray_transport.hearing.sources.DeviceSource); input overflows
  are counted and the frames they lost skipped in the index.
- `file`: a WAV/FLAC file replayed at real speed from start-up (optionally looped).
- `sim`: the simulator's mock/contact_mic re-chunked to `chunk_frames`, indices and stamps
  kept; jumps in its first_sample_index are counted as dropped frames. Its chunks are checked
  as slip_detector_node checks its own (tray_transport.hearing.stream_check.AudioStreamCheck, with the
  configured `sample_rate` and `channels`): one of another rate or channel count, empty,
  not whole frames, non-finite, out of order or repeated is dropped with a rate-limited
  warning and counted (`refused_chunks`); an index jump of over MAX_AUDIO_GAP_S of audio, or
  stamps that start again after a silence, count as a restart, not as dropped frames.

Names are relative, resolved in the node's namespace (`-r __ns:=/cell1`: /cell1/audio/contact_mic,
/cell1/mic_capture/record); /diagnostics is global, by ROS convention. The parameters are
MicCaptureSettings (tray_transport.ros.parameters): frame_id, record_dir and record_segment_s
are settable at run time, the source's and the publisher's are read-only with the reason.

Counters (chunks, frames, overruns, dropped frames, restarts, refused chunks) go to /diagnostics
(diagnostic_msgs/DiagnosticArray) and the log every `report_period`. `~/record`
(std_srvs/SetBool) true starts recording the published chunks to rosbag2 (mcap) under
`<record_dir>/contact_mic_<UTC time>/`, split into closed bags of `record_segment_s` (a crash
loses at most the last), each message stamped with its publication time; false stops.
Recordings stay under the recordings root, `record_dir` as given at start-up ('~'
expanded, resolved): `record_dir` may be changed at run time to that root or a folder under
it (a relative value is taken from the root); a value that resolves elsewhere (`/`, `..`
out of it, `~user`, a symbolic link pointing out) is refused with the reason, and the
folder is checked again when a recording starts.
"""

from __future__ import annotations

import array
import dataclasses
import datetime
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy, qos_profile_sensor_data
from rclpy.serialization import serialize_message
from std_srvs.srv import SetBool
from tray_transport_interfaces.msg import AudioChunk

from tray_transport.data.recording import RELIABLE_QOS, SENSOR_DATA_QOS, SegmentedRecorder, folder_under
from tray_transport.hearing.sources import (
    CHUNK_FRAMES_MAX,
    CHUNK_FRAMES_MIN,
    AudioBlock,
    DeviceSource,
    FileSource,
    Rechunker,
)
from tray_transport.hearing.stream_check import AudioStreamCheck, BadAudio
from tray_transport.ros.conversions import nanoseconds_to_time, time_to_nanoseconds
from tray_transport.ros.draining import create_draining_subscription
from tray_transport.ros.parameters import FIXED_AT_START, SettingsParameters, setting
from tray_transport.ros.runner import run_node

SOURCES = ("device", "file", "sim")
AUDIO_CHUNK_TYPE = "tray_transport_interfaces/msg/AudioChunk"


AT_START = FIXED_AT_START


@dataclasses.dataclass
class MicCaptureSettings:
    """mic_capture's parameters (config/mic_capture.yaml overrides the defaults)."""

    source: str = setting(
        "sim", 'Where the audio comes from: "device", "file" or "sim"', read_only=f"{AT_START} (the source is opened)"
    )
    chunk_frames: int = setting(
        1024,
        "Frames per published AudioChunk",
        low=CHUNK_FRAMES_MIN,
        high=CHUNK_FRAMES_MAX,
        read_only=f"{AT_START} (the source is opened)",
    )
    audio_topic: str = setting(
        "audio/contact_mic",
        "Published AudioChunk topic (relative: in the node's namespace)",
        read_only=f"{AT_START} (the publisher is made)",
    )
    frame_id: str = setting("tray", "header.frame_id: the microphone's mounting frame")
    reliable: bool = setting(
        False,
        "Publish with reliable QoS instead of sensor-data (best effort)",
        read_only=f"{AT_START} (the publisher's QoS)",
    )
    device: str = setting(
        "",
        "device: PortAudio device name (or a unique part) or index; empty: default input",
        read_only=f"{AT_START} (the source is opened)",
    )
    sample_rate: int = setting(
        44100,
        "device: sampling rate; sim: the rate its chunks must have",
        unit="Hz",
        low=1,
        high=1_000_000,
        read_only=f"{AT_START} (the source is opened)",
    )
    channels: int = setting(
        1,
        "device: channels to capture; sim: the channel count its chunks must have",
        low=1,
        high=64,
        read_only=f"{AT_START} (the source is opened)",
    )
    clock_sync_period: float = setting(
        1.0,
        "device: time between measurements of the stream-to-ROS clock offset",
        unit="s",
        low=0.01,
        high=3600.0,
        read_only=f"{AT_START} (the timer is made)",
    )
    file_path: str = setting("", "file: the WAV/FLAC file to replay", read_only=f"{AT_START} (the source is opened)")
    loop: bool = setting(
        False, "file: start again at the end of the file", read_only=f"{AT_START} (the source is opened)"
    )
    sim_topic: str = setting(
        "mock/contact_mic",
        "sim: the simulator's AudioChunk topic (relative: in the node's namespace)",
        read_only=f"{AT_START} (the subscription is made)",
    )
    record_segment_s: float = setting(
        10.0,
        "Recordings are split into closed bags of this length (recordings started from then on)",
        unit="s",
        low=0.1,
        high=86400.0,
    )
    report_period: float = setting(
        5.0,
        "Time between diagnostics reports and log lines",
        unit="s",
        low=0.01,
        high=3600.0,
        read_only=f"{AT_START} (the timer is made)",
    )
    record_dir: str = setting(
        "~/.ros/tray_transport/recordings",
        "~/record writes <record_dir>/contact_mic_<UTC time>/; its start-up value is the recordings root, and at "
        "run time it may be set to that root or a folder under it (relative: from the root)",
    )

    def __post_init__(self):
        if self.source not in SOURCES:
            raise ValueError(f"source must be one of {', '.join(SOURCES)}, got {self.source!r}")


class MicCaptureNode(Node):
    def __init__(self):
        super().__init__("mic_capture")
        self.record_root: Path | None = None  # set below: record_dir's start-up value is the root itself
        self.parameters = SettingsParameters(self, MicCaptureSettings, check=self._check_record_dir)
        settings = self.parameters.settings
        self.source_kind = settings.source
        chunk_frames, reliable, device = settings.chunk_frames, settings.reliable, settings.device
        sample_rate, channels, file_path = settings.sample_rate, settings.channels, settings.file_path
        # The recordings root: record_dir as given at start-up; run-time values must stay inside it.
        self.record_root = Path(settings.record_dir).expanduser().resolve()

        self.qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE) if reliable else qos_profile_sensor_data
        self._bag_qos = RELIABLE_QOS if reliable else SENSOR_DATA_QOS
        self._publisher = self.create_publisher(AudioChunk, settings.audio_topic, self.qos)
        # /diagnostics is global by ROS convention (diagnostic_aggregator reads it); statuses carry the node's name.
        self._diagnostics = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.create_service(SetBool, "~/record", self._on_record)
        self.recorder: SegmentedRecorder | None = None
        self.chunks = self.frames = self.refused_chunks = 0
        self.device = self.file = self.rechunker = None
        try:
            if self.source_kind == "device":
                self._wake = self.create_guard_condition(self._publish_device_blocks)
                self.device = DeviceSource(
                    int(device) if device.isdigit() else (device or None),
                    sample_rate,
                    channels,
                    chunk_frames,
                    lambda: self.get_clock().now().nanoseconds,
                    on_block=self._wake.trigger,
                )
                self.create_timer(settings.clock_sync_period, self.device.sync_clock)
                self.device.start()
                self.hardware_id = self.device.device_name
            elif self.source_kind == "file":
                if not file_path:
                    raise ValueError("source 'file' needs file_path")
                # The replay's clock starts at the first timer tick, once the node spins: started
                # here, the time until then would come out as a burst of chunks.
                self.file = FileSource(file_path, chunk_frames, loop=settings.loop)
                self._file_timer = self.create_timer(
                    chunk_frames / self.file.sample_rate / 4, self._publish_file_blocks
                )
                self.hardware_id = file_path
            else:
                self.rechunker = Rechunker(chunk_frames)
                self._sim_check = AudioStreamCheck(sample_rate, channels)
                create_draining_subscription(
                    self,
                    AudioChunk,
                    settings.sim_topic,
                    self._on_sim_chunk,
                    QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT),
                )
                self.hardware_id = self.resolve_topic_name(settings.sim_topic)
        except ValueError as error:
            self.get_logger().fatal(f"cannot open the {self.source_kind} source: {error}")
            raise SystemExit(2) from error
        self.create_timer(settings.report_period, self._report)
        self.get_logger().info(
            f"mic capture up: {self.source_kind} ({self.hardware_id}) -> {self._publisher.topic_name}, "
            f"{chunk_frames} frames per chunk, {'reliable' if reliable else 'sensor-data'} QoS"
        )

    def _check_record_dir(self, settings: MicCaptureSettings) -> None:
        """A run-time record_dir must resolve to the recordings root or a folder under it (ValueError)."""
        if self.record_root is None:  # at start-up the value is the root
            return
        try:
            folder_under(self.record_root, settings.record_dir)
        except (ValueError, OSError, RuntimeError) as error:  # OSError, RuntimeError: a symlink loop
            raise ValueError(f"record_dir refused: {error}") from None

    # Sources -----------------------------------------------------------------------------------
    def _publish_device_blocks(self) -> None:
        for block in self.device.take():
            self._publish(block)

    def _publish_file_blocks(self) -> None:
        for block in self.file.take(self.get_clock().now().nanoseconds):
            self._publish(block)
        if self.file.finished:
            self._file_timer.cancel()
            self.get_logger().info(f"replayed {self.file.frames_released} frames of {self.hardware_id}")

    def _on_sim_chunk(self, msg: AudioChunk) -> None:
        stamp_ns = time_to_nanoseconds(msg.header.stamp)
        try:
            checked = self._sim_check.check(
                stamp_ns, msg.sample_rate, msg.channels, msg.first_sample_index, msg.data, arrival=time.monotonic()
            )
        except BadAudio as error:
            self.refused_chunks += 1
            self.get_logger().warning(f"dropping a chunk of {self.hardware_id}: {error}", throttle_duration_sec=2.0)
            return
        if checked.restarted:
            self.get_logger().warning(f"{self.hardware_id} restarted: {checked.reason}", throttle_duration_sec=2.0)
        block = AudioBlock(checked.frames, msg.sample_rate, msg.first_sample_index, stamp_ns)
        for chunk in self.rechunker.push(block, restarted=checked.restarted):
            self._publish(chunk)

    def _publish(self, block: AudioBlock) -> None:
        msg = AudioChunk()
        msg.header.stamp = nanoseconds_to_time(block.stamp_ns)
        msg.header.frame_id = self.parameters.settings.frame_id
        msg.sample_rate = block.sample_rate
        msg.channels = block.channels
        msg.first_sample_index = block.first_sample_index
        msg.data = array.array("f", np.ascontiguousarray(block.samples, dtype=np.float32).tobytes())  # interleaved
        self._publisher.publish(msg)
        self.chunks += 1
        self.frames += block.frames
        if self.recorder is not None:
            self.recorder.write(self._publisher.topic_name, self.get_clock().now().nanoseconds, serialize_message(msg))

    # Counters, recording -----------------------------------------------------------------------
    def counters(self) -> dict[str, int]:
        source = self.device or self.rechunker
        return {
            "chunks": self.chunks,
            "frames": self.frames,
            "overruns": getattr(source, "overruns", 0),
            "dropped_frames": getattr(source, "dropped_frames", 0),
            "restarts": getattr(source, "restarts", 0),
            "refused_chunks": self.refused_chunks,
        }

    def _report(self) -> None:
        counters = self.counters()
        status = DiagnosticStatus(
            name=f"{self.get_name()}: contact microphone ({self.source_kind})", hardware_id=self.hardware_id
        )
        lossy = counters["overruns"] or counters["dropped_frames"]
        status.level = DiagnosticStatus.WARN if lossy else DiagnosticStatus.OK
        status.message = "samples lost" if lossy else "ok"
        values = {**counters, "recording": str(self.recorder.folder) if self.recorder else ""}
        if self.device is not None:
            values["clock_offset_ns"] = self.device.clock_offset_ns
            values["clock_offset_uncertainty_ns"] = self.device.clock_offset_uncertainty_ns
        status.values = [KeyValue(key=k, value=str(v)) for k, v in values.items()]
        report = DiagnosticArray(status=[status])
        report.header.stamp = self.get_clock().now().to_msg()
        self._diagnostics.publish(report)
        self.get_logger().info(", ".join(f"{k} {v}" for k, v in values.items() if v != ""))

    def _on_record(self, request: SetBool.Request, response: SetBool.Response) -> SetBool.Response:
        if request.data:
            if self.recorder is not None:
                response.success, response.message = False, f"already recording to {self.recorder.folder}"
                return response
            stamp = datetime.datetime.now(datetime.UTC).strftime("%Y%m%dT%H%M%S_%fZ")
            try:  # again: a folder under the root may have become a link out of it since it was set
                folder = folder_under(self.record_root, self.parameters.settings.record_dir) / f"contact_mic_{stamp}"
            except (ValueError, OSError, RuntimeError) as error:
                response.success, response.message = False, f"not recording: {error}"
                return response
            try:
                self.recorder = SegmentedRecorder(folder, self.parameters.settings.record_segment_s)
            except OSError as error:
                response.success, response.message = False, f"cannot record to {folder}: {error}"
                return response
            self.recorder.add_topic(self._publisher.topic_name, AUDIO_CHUNK_TYPE, self._bag_qos)  # as remapped
            response.success, response.message = True, str(folder)
        elif self.recorder is None:
            response.success, response.message = False, "not recording"
        else:
            recorder, self.recorder = self.recorder, None
            recorder.close()
            response.success = True
            response.message = (
                f"{recorder.folder}: {recorder.message_count} chunks in {recorder.segments_closed} bag(s)"
            )
        self.get_logger().info(f"record {request.data}: {response.message}")
        return response

    def destroy_node(self):
        if self.device is not None:
            self.device.stop()
        if self.file is not None:
            self.file.close()
        if self.recorder is not None:
            self.recorder.close()  # Ctrl-C leaves the last segment complete too
        super().destroy_node()


def main(args=None):
    run_node(MicCaptureNode, args)


if __name__ == "__main__":
    main()
