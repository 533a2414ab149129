# Parameters of mic_capture_node (the contact microphone on audio/contact_mic).
# Keyed /**: applies to the node whatever its name and namespace (`-r __ns:=/cell1`); topic names
# are relative, resolved in the node's namespace. Descriptions, ranges and which parameters are settable
# at run time: `ros2 param describe <node> <name>`, or the node's settings dataclass.
/**:
  ros__parameters:
    source: sim                 # device (a sound card), file (WAV/FLAC replay) or sim (mock/contact_mic)
    chunk_frames: 1024          # frames per AudioChunk, 512-2048
    audio_topic: audio/contact_mic
    frame_id: tray              # the microphone's mounting frame
    reliable: false             # false: sensor-data QoS (best effort); true: reliable
    sample_rate: 44100          # Hz: device: captured at; sim: the rate its chunks must have (others are dropped)
    channels: 1                 # device: captured; sim: the channel count its chunks must have
    # source: device (PortAudio through sounddevice)
    device: ""                  # name (or a unique part of it, e.g. "USB") or index; empty: the default input
    clock_sync_period: 1.0      # s between measurements of the stream-to-ROS clock offset
    # source: file
    file_path: ""
    loop: false
    # source: sim
    sim_topic: mock/contact_mic
    # ~/record (std_srvs/SetBool): rosbag2 (mcap) under <record_dir>/contact_mic_<UTC time>/
    # This start-up value is the recordings root: at run time record_dir may only be set to it or a
    # folder under it (relative: from it); values resolving elsewhere are refused.
    record_dir: ~/.ros/tray_transport/recordings   # "~" is expanded
    record_segment_s: 10.0      # closed bags of this many s: a crash loses at most the last
    report_period: 5.0          # s between /diagnostics reports and log lines
