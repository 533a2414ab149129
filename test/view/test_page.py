"""CellPage.refresh sends the browsers what changed and nothing else: the arm when it moves, the margin
plot when a motion's margin arrives and then at most every MARGIN_EVERY refreshes as it executes."""

import socket
import types

import numpy as np
import pytest

from tray_transport.model.description import PAPER_START_POSITIONS
from tray_transport.model.robot import TrayRobot
from tray_transport.view.page import MARGIN_EVERY, CellPage


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def page():
    page = CellPage(TrayRobot(), port=free_port())
    # The handles' sends, seen as assignments to stand-ins (a viser handle sends on every assignment).
    page._arm = types.SimpleNamespace(points=None)
    page._tray = types.SimpleNamespace(position=None, wxyz=None)
    page._margin_plot = types.SimpleNamespace(data=None)
    yield page
    page.close()


def sends(page, refreshes: int, between=lambda i: None) -> tuple[int, int]:
    """(arm updates, margin updates) over `refreshes` refreshes, `between(i)` before each."""
    arm = margin = 0
    for i in range(refreshes):
        between(i)
        points, data = page._arm.points, page._margin_plot.data
        page.refresh()
        arm += page._arm.points is not points
        margin += page._margin_plot.data is not data
    return arm, margin


def test_an_arm_at_rest_is_sent_once(page):
    page.set_joint_positions(PAPER_START_POSITIONS)
    assert sends(page, 20) == (1, 0)
    q = np.array(PAPER_START_POSITIONS)
    moved = sends(page, 10, lambda i: page.set_joint_positions(q + 0.001 * (i + 1)))
    assert moved == (10, 0)
    page.set_objects([("cube", (0.0, 0.0, 0.025), (0, 200, 0))])
    assert sends(page, 5) == (1, 0)  # an object placed: the arm's scene again, once


def test_the_margin_is_sent_on_arrival_then_at_most_every_few_refreshes(page):
    times = np.linspace(0.0, 1.0, 50)
    page.set_margin(times, 2.0 - times, 1.5 - times, "learned")
    assert sends(page, 1) == (0, 1)
    executing = sends(page, 4 * MARGIN_EVERY, lambda i: page.set_margin_now(0.01 * (i + 1)))[1]
    assert executing == 4
    assert sends(page, 10)[1] == 0  # the motion over, "now" still: nothing to send
