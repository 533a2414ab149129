"""The view's web page (viser): the arm, tray and objects in 3-D; the contact microphone's spectrogram
with the heard onsets; the friction margin along the executing motion; alpha(v) of each friction model
version. Served on 127.0.0.1 only (`host` to open it wider, as DDS stays on loopback).

Updates arrive from any thread at their streams' rates and are kept; `refresh()` (the caller's timer,
~20 Hz) sends the latest of each to the browsers, so a 500 Hz joint state stream costs 20 scene
updates a second, and nothing is sent of what has not changed (an arm at rest costs nothing).
Positions in `base` (the page's world frame, z up), m.
"""

from __future__ import annotations

import contextlib
import io
import threading
from collections.abc import Sequence

import numpy as np
import viser
from numpy.typing import ArrayLike
from scipy.spatial.transform import Rotation

from tray_transport.model.robot import TrayRobot
from tray_transport.view.cell_state import ArmSkeleton, SpectrogramStrip

ARM_COLOUR, TRAY_COLOUR, PATH_COLOUR = (90, 110, 140), (200, 200, 205), (50, 115, 255)
ONSET_COLOUR = (220, 30, 30)  # red is kept for slips: the onsets in 3-D and on the spectrogram
ARM_THICKNESS_M = 0.05
OBJECT_RADIUS_M = 0.02
MAX_ALPHA_VERSIONS = 6  # alpha(v) curves drawn: the newest versions
SPECTROGRAM_EVERY = 10  # refreshes per spectrogram image (2 Hz at 20 Hz): its STFT and PNG are the costliest
MARGIN_EVERY = 4  # refreshes per update of the margin's "executed so far" (5 Hz at 20 Hz): the whole plot is resent


def _same_arm(sent: tuple[np.ndarray, list] | None, q: np.ndarray, objects: list) -> bool:
    """Whether the browsers show the arm at `q` (rad) with `objects` already."""
    if sent is None or not np.array_equal(sent[0], q) or len(sent[1]) != len(objects):
        return False
    return all(
        a[0] == b[0] and np.array_equal(a[1], b[1]) and a[2] == b[2] for a, b in zip(sent[1], objects, strict=True)
    )


def wxyz(rotation: np.ndarray) -> tuple[float, float, float, float]:
    x, y, z, w = Rotation.from_matrix(rotation).as_quat()
    return (float(w), float(x), float(y), float(z))


class CellPage:
    """One page of a cell; open `url` in a browser."""

    def __init__(self, robot: TrayRobot, port: int = 8080, host: str = "127.0.0.1", title: str = "tray_transport"):
        self.robot = robot
        self.skeleton = ArmSkeleton(robot)
        with contextlib.redirect_stdout(io.StringIO()):  # viser prints a banner whatever `verbose` says
            self.server = viser.ViserServer(host=host, port=port, label=title, verbose=False)
        self.url = f"http://{host}:{self.server.get_port()}"
        self._lock = threading.Lock()
        self._q: np.ndarray | None = None
        self._objects: list[tuple[str, np.ndarray, tuple[int, int, int]]] = []
        self._strip: SpectrogramStrip | None = None
        self._onset_samples: list[int] = []
        self._audio_new = False
        self._refreshes = 0
        self._margin: tuple[np.ndarray, np.ndarray, np.ndarray, str] | None = None
        self._margin_now = 0.0
        self._alphas: dict[str, list[tuple[int, np.ndarray, np.ndarray]]] = {}
        # What the browsers have: the arm's joint positions and objects, the margin and its "now", the status.
        self._sent_arm: tuple[np.ndarray, list] | None = None
        self._sent_margin: tuple[object, float] | None = None
        self._sent_status = ""
        self._build()

    def _build(self) -> None:
        scene, gui = self.server.scene, self.server.gui
        scene.set_up_direction("+z")
        self.server.initial_camera.position = (1.7, -1.3, 1.2)
        self.server.initial_camera.look_at = (0.35, 0.35, 0.2)
        scene.add_grid("/floor", width=2.0, height=2.0, cell_size=0.1)
        scene.add_frame("/base", axes_length=0.15, axes_radius=0.006)
        zero = np.zeros((len(self.skeleton.frames) - 1, 2, 3))
        self._arm = scene.add_line_segments("/arm", zero, ARM_COLOUR, thickness=ARM_THICKNESS_M)
        tray = self.robot.config.tray
        self._tray = scene.add_cylinder("/tray", radius=tray.radius, height=0.006, color=TRAY_COLOUR)
        self._object_handles: list = []
        self._path = None
        self._onset_handles: list = []
        self.status = gui.add_markdown("**waiting for the cell** (joint_states)")
        # PNG: JPEG's chroma subsampling smears the onsets' red lines into the background.
        blank = np.zeros((8, 8, 3), dtype=np.uint8)
        self._spectrogram = gui.add_image(
            blank, label="contact microphone (last 10 s; red: heard onsets)", format="png"
        )
        self._margin_plot = gui.add_uplot(
            (np.zeros(1), np.zeros(1), np.zeros(1), np.zeros(1)),
            (
                viser.uplot.Series(label="t (s)"),
                viser.uplot.Series(label="Coulomb", stroke="#888888", width=1.5),
                viser.uplot.Series(label="model", stroke="#3273ff", width=2),
                viser.uplot.Series(label="executed", stroke="#1b2a49", width=3),
            ),
            title="friction margin of the executing motion (m/s^2)",
            scales={"x": {"time": False, "auto": True}},
            aspect=2.0,
        )
        self._alpha_plot = None
        self.events = gui.add_markdown("no slip heard yet")

    # Updates, from any thread -----------------------------------------------------------------
    def set_joint_positions(self, q: ArrayLike) -> None:
        with self._lock:
            self._q = np.asarray(q, dtype=float).copy()

    def set_objects(self, objects: Sequence[tuple[str, ArrayLike, tuple[int, int, int]]]) -> None:
        """(name, centroid in `tray` (m), RGB colour) per object."""
        with self._lock:
            self._objects = [(name, np.asarray(c, dtype=float), colour) for name, c, colour in objects]

    def set_tray_path(self, points: ArrayLike) -> None:
        """The planned tray path, (n, 3) in `base`."""
        points = np.asarray(points, dtype=float)
        if len(points) < 2:
            return
        segments = np.stack([points[:-1], points[1:]], axis=1)
        if self._path is not None:
            self._path.remove()
        self._path = self.server.scene.add_line_segments("/plan/tray_path", segments, PATH_COLOUR, thickness=0.006)

    def set_onsets(self, onsets: Sequence[tuple[str, ArrayLike]]) -> None:
        """Heard slip onsets: (object name, where it was in `base`)."""
        for handle in self._onset_handles:
            handle.remove()
        self._onset_handles = [
            self.server.scene.add_icosphere(
                f"/slips/{index}", radius=0.015, color=ONSET_COLOUR, position=tuple(np.asarray(p, dtype=float))
            )
            for index, (_, p) in enumerate(onsets)
        ]

    def add_audio(self, sample_rate: int, first_sample_index: int, samples: ArrayLike) -> None:
        with self._lock:
            if self._strip is None or self._strip.sample_rate != sample_rate:
                self._strip = SpectrogramStrip(sample_rate)
            self._strip.add(first_sample_index, samples)
            self._audio_new = True

    def add_heard_onset(self, sample_index: int | None, line: str) -> None:
        """A slip heard: its onset's index in the microphone stream (None: not known) and a line of text."""
        with self._lock:
            if sample_index is not None:
                self._onset_samples = [*self._onset_samples[-19:], sample_index]
        lines = [line, *[x for x in self.events.content.splitlines() if x.startswith("- ")][:7]]
        self.events.content = "\n".join(f"- {x.removeprefix('- ')}" for x in lines)

    def set_margin(self, times: ArrayLike, coulomb: ArrayLike, model: ArrayLike, model_name: str) -> None:
        """The executing motion's smallest friction margin over its objects, Coulomb and under the model."""
        with self._lock:
            self._margin = (np.asarray(times, float), np.asarray(coulomb, float), np.asarray(model, float), model_name)
            self._margin_now = 0.0

    def set_margin_now(self, seconds_into_motion: float) -> None:
        with self._lock:
            self._margin_now = float(seconds_into_motion)

    def add_friction_model(self, name: str, version: int, speeds: ArrayLike, alphas: ArrayLike) -> None:
        with self._lock:
            versions = [v for v in self._alphas.get(name, []) if v[0] != version]
            versions.append((version, np.asarray(speeds, float), np.asarray(alphas, float)))
            self._alphas[name] = sorted(versions, key=lambda v: v[0])[-MAX_ALPHA_VERSIONS:]
        self._draw_alphas()

    # Sent to the browsers -------------------------------------------------------------------------
    def refresh(self) -> None:
        """Send the latest of each stream (call at ~20 Hz)."""
        with self._lock:
            q, objects, margin, now = self._q, list(self._objects), self._margin, self._margin_now
            strip = self._strip if self._audio_new and self._refreshes % SPECTROGRAM_EVERY == 0 else None
            if strip is not None:
                self._audio_new = False
                image = strip.image()
                columns = [strip.column_of(i) for i in self._onset_samples]
            margin_due = margin is not None and (
                self._sent_margin is None
                or self._sent_margin[0] is not margin
                or (self._sent_margin[1] != now and self._refreshes % MARGIN_EVERY == 0)
            )
            self._refreshes += 1
        if q is not None and not _same_arm(self._sent_arm, q, objects):
            self._draw_arm(q, objects)
            self._sent_arm = (q, objects)
        if strip is not None:
            for column in columns:
                if column is not None and 0 <= int(column) < image.shape[1]:
                    image[:, max(0, int(column) - 2) : int(column) + 3] = ONSET_COLOUR
            self._spectrogram.image = image
        if margin_due:
            times, coulomb, model, _ = margin
            self._margin_plot.data = (times, coulomb, model, np.where(times <= now, model, np.nan))
            self._sent_margin = (margin, now)

    def _draw_arm(self, q: np.ndarray, objects) -> None:
        origins = self.skeleton.origins(q)
        tray = self.robot.tray_pose(q)
        with self.server.atomic():
            self._arm.points = np.stack([origins[:-1], origins[1:]], axis=1)
            self._tray.position, self._tray.wxyz = tuple(tray[:3, 3] - 0.003 * tray[:3, 2]), wxyz(tray[:3, :3])
            while len(self._object_handles) > len(objects):
                self._object_handles.pop().remove()
            while len(self._object_handles) < len(objects):
                index = len(self._object_handles)
                self._object_handles.append(
                    self.server.scene.add_icosphere(f"/objects/{index}", radius=OBJECT_RADIUS_M, color=(0, 0, 0))
                )
            for handle, (_, centroid, colour) in zip(self._object_handles, objects):
                handle.position = tuple(tray[:3, :3] @ centroid + tray[:3, 3])
                handle.color = colour
        names = ", ".join(name for name, _, _ in objects) or "no objects"
        status = f"**cell live**: tray at {np.round(tray[:3, 3], 3).tolist()} m in `base`; {names}"
        if status != self._sent_status:
            self.status.content = self._sent_status = status

    def _draw_alphas(self) -> None:
        with self._lock:
            curves = [(n, v, s, a) for n, versions in self._alphas.items() for v, s, a in versions]
        if not curves:
            return
        grid = np.linspace(0.0, max(float(s[-1]) for _, _, s, _ in curves), 100)
        data = (grid, *[np.interp(grid, s, a) for _, _, s, a in curves])
        series = (viser.uplot.Series(label="|v| (m/s)"),) + tuple(
            viser.uplot.Series(label=f"{n} v{v}", stroke=f"hsl({100 + (41 * i) % 180}, 70%, 40%)", width=2)
            for i, (n, v, _, _) in enumerate(curves)
        )
        if self._alpha_plot is not None:
            self._alpha_plot.remove()
        self._alpha_plot = self.server.gui.add_uplot(
            data,
            series,
            title="alpha(|v|) of the friction models",
            scales={"x": {"time": False, "auto": True}, "y": {"auto": False, "range": (0.0, 1.05)}},
            aspect=2.0,
        )

    def close(self) -> None:
        self.server.stop()
