"""visualization_msgs/MarkerArray for RViz and Foxglove: the objects on the tray, the planned tray path
and the heard slip onsets, all on one relative topic (`markers`, latched), each in its own namespace.

Three nodes publish on it, each what it alone knows: the mock driver the simulator's objects (ground
truth), the planner its last plan's tray path, the slip detector the onsets it heard. One MarkerArray
display in RViz shows them all; a namespace can be switched off there.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

MARKERS_TOPIC = "markers"
OBJECTS_NS, TRAY_PATH_NS, SLIP_ONSETS_NS = "objects", "planned_tray_path", "slip_onsets"
OBJECT_DIAMETER_M = 0.04  # objects are point masses to the physics; drawn as 4 cm cylinders
TRAY_PATH_WIDTH_M = 0.005
SLIP_ONSET_DIAMETER_M = 0.03

AT_REST = ColorRGBA(r=0.2, g=0.75, b=0.3, a=1.0)  # green
SLIDING = ColorRGBA(r=1.0, g=0.6, b=0.0, a=1.0)  # orange
FELL_OFF = ColorRGBA(r=0.85, g=0.1, b=0.1, a=1.0)  # red
TRAY_PATH = ColorRGBA(r=0.2, g=0.45, b=1.0, a=1.0)  # blue
SLIP_ONSET = ColorRGBA(r=0.85, g=0.1, b=0.1, a=0.8)


def object_colour(sliding: bool, fell_off: bool) -> ColorRGBA:
    """Red once off the tray, orange while sliding, green at rest."""
    return FELL_OFF if fell_off else SLIDING if sliding else AT_REST


def object_markers(
    stamp: Time, names: Sequence[str], positions: np.ndarray, sliding: Sequence[bool], fell_off: Sequence[bool]
) -> MarkerArray:
    """One cylinder per object in the `tray` frame: `positions` (n, 3) centroids (x, y on the tray, z the
    centroid height, m), standing on the tray (height twice the centroid's), coloured by its state.
    A DELETEALL first, so that objects removed since the last array disappear."""
    markers = [Marker(ns=OBJECTS_NS, action=Marker.DELETEALL)]
    for index, (name, position, slides, fell) in enumerate(zip(names, positions, sliding, fell_off)):
        marker = Marker(ns=OBJECTS_NS, id=index, type=Marker.CYLINDER, action=Marker.ADD, text=name)
        marker.header.stamp, marker.header.frame_id = stamp, "tray"
        height = max(2.0 * float(position[2]), 1e-3)
        marker.pose.position.x, marker.pose.position.y = float(position[0]), float(position[1])
        marker.pose.position.z = height / 2
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = OBJECT_DIAMETER_M
        marker.scale.z = height
        marker.color = object_colour(bool(slides), bool(fell))
        markers.append(marker)
    return MarkerArray(markers=markers)


def tray_path_marker(stamp: Time, tray_positions: np.ndarray, frame_id: str = "base") -> MarkerArray:
    """The planned tray origin's path, (n, 3) positions in `frame_id` (m), as a line strip."""
    marker = Marker(ns=TRAY_PATH_NS, id=0, type=Marker.LINE_STRIP, action=Marker.ADD)
    marker.header.stamp, marker.header.frame_id = stamp, frame_id
    marker.pose.orientation.w = 1.0
    marker.scale.x = TRAY_PATH_WIDTH_M
    marker.color = TRAY_PATH
    marker.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in tray_positions]
    return MarkerArray(markers=[marker])


def slip_onset_markers(onsets: Sequence[tuple[Time, np.ndarray, str]], frame_id: str = "base") -> MarkerArray:
    """Each heard onset (stamp, the sliding object's position in `frame_id` then, m, its name) as a sphere,
    id = its index in `onsets`: the whole list every time, so a late joiner of the latched topic sees all."""
    markers = []
    for index, (stamp, position, name) in enumerate(onsets):
        marker = Marker(ns=SLIP_ONSETS_NS, id=index, type=Marker.SPHERE, action=Marker.ADD, text=name)
        marker.header.stamp, marker.header.frame_id = stamp, frame_id
        marker.pose.position.x, marker.pose.position.y, marker.pose.position.z = (float(v) for v in position)
        marker.pose.orientation.w = 1.0
        marker.scale.x = marker.scale.y = marker.scale.z = SLIP_ONSET_DIAMETER_M
        marker.color = SLIP_ONSET
        markers.append(marker)
    return MarkerArray(markers=markers)
