"""Read one execution of a data collection back: its audio, joint states and planned trajectory.

`tray-transport collect --out data/grid` records every execution of the grid into a rosbag2
(mcap) bag of its own under data/grid/bags/. Give this script one bag, or the collection
folder to read its first bag (in name order):

    .venv/bin/python examples/read_collection_bag.py data/grid
"""

import sys
from pathlib import Path

from tray_transport.data.collection import load_recorded_trial
from tray_transport.data.recording import PARTIAL_SUFFIX, read_bag

JOINT_STATES = "/joint_states"
TRAJECTORY = "/scaled_joint_trajectory_controller/joint_trajectory"  # the plan, as sent to the driver


def main(path: Path) -> int:
    if not (path / "metadata.yaml").exists():  # a collection folder: its first closed bag
        path = sorted(p for p in (path / "bags").iterdir() if not p.name.endswith(PARTIAL_SUFFIX))[0]

    # The microphone's first channel as one array (dropped chunks as silence), and where it
    # starts relative to the motion start (the trajectory's header stamp), in s.
    trial = load_recorded_trial(path)

    # Every message with its topic and its record stamp (ns), deserialised.
    joint_states, trajectory = 0, None
    for topic, _stamp_ns, message in read_bag(path):
        if topic == JOINT_STATES:
            joint_states += 1
        elif topic == TRAJECTORY:
            trajectory = message

    end = trajectory.points[-1].time_from_start  # the motion's duration: its last point's time
    print(f"bag: {path.name}")
    print(f"audio: {len(trial.audio) / trial.sample_rate:.6f} s at {trial.sample_rate} Hz")
    print(f"audio start: {trial.audio_start:+.6f} s from the motion start")
    print(f"joint states: {joint_states}")
    print(f"planned trajectory: {len(trajectory.points)} points, {end.sec + end.nanosec * 1e-9:.6f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main(Path(sys.argv[1])))
