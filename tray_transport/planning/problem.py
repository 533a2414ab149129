"""What the planner is asked (TransportProblem) and what it answers (PlanResult), with their outcomes.

Joint vectors are in the robot's joint order, rad; times in s. PlanOutcome says how a plan ended
(after nav2_simple_commander's TaskResult and ruckig's Result); StepStatus says how the SQP at
one t_step ended, which is what the t_step search branches on.
"""

from __future__ import annotations

import dataclasses
import enum
import math
from collections.abc import Sequence

import numpy as np

from tray_transport.model.objects import TransportedObject
from tray_transport.model.trajectory import JointTrajectoryData
from tray_transport.physics.friction import FrictionModel


@dataclasses.dataclass
class TransportProblem:
    """A transport from q_start (at rest) to q_goal (at rest) with objects on the tray.

    friction None means no friction constraint ('none').
    """

    q_start: np.ndarray
    q_goal: np.ndarray
    objects: list[TransportedObject]
    friction: FrictionModel | None = dataclasses.field(default_factory=FrictionModel.coulomb)
    duration: float = 0.0  # s; > 0 plans exactly this duration instead of the fastest
    max_planning_time: float = 0.0  # s; 0: the settings' max_planning_time, which also caps it


class PlanOutcome(enum.Enum):
    """How a plan ended. The first three return a verified trajectory (PlanResult.success)."""

    TIME_OPTIMAL = "time-optimal"  # the t_step search closed its bracket
    BEST_FOUND = "best found"  # the time limit ended the search: the fastest verified trajectory found
    REQUESTED_DURATION = "requested duration"  # exactly the duration asked for
    INFEASIBLE = "infeasible"  # no trajectory (of the requested duration) satisfies the constraints
    TIME_LIMIT = "time limit"  # the time limit came before any (requested) feasible trajectory
    INVALID_REQUEST = "invalid request"  # the problem itself is wrong (states, duration, time limit)


@dataclasses.dataclass
class PlanResult:
    success: bool
    message: str
    t_step: float = math.nan
    positions: np.ndarray | None = None  # (H+1, 6) rad
    velocities: np.ndarray | None = None  # (H+1, 6) rad/s
    accelerations: np.ndarray | None = None  # (H+1, 6) rad/s^2
    planning_time: float = 0.0  # s
    sqp_iterations: int = 0
    qp_solves: int = 0
    search_steps: int = 0  # t_step values tried with the SQP
    min_friction_margin: float = math.inf  # m/s^2 over the 500 Hz samples (inf: no objects)
    min_normal_acceleration: float = math.inf  # m/s^2 over the 500 Hz samples
    # True when the t_step search closed its bracket: no feasible trajectory is more than
    # horizon * t_step_tolerance shorter. False for a requested duration, and when the time
    # limit ended the search first (the trajectory is feasible and verified all the same).
    time_optimal: bool = False
    # s: no trajectory of this duration or shorter was found feasible (the joint-limit bound,
    # or the longest t_step the SQP found infeasible, times H); the optimum lies between it
    # and `duration`.
    duration_infeasible_below: float = 0.0
    outcome: PlanOutcome = PlanOutcome.INVALID_REQUEST

    @property
    def duration(self) -> float:
        return self.t_step * (len(self.positions) - 1) if self.positions is not None else math.nan

    def trajectory(self, joint_names: Sequence[str]) -> JointTrajectoryData:
        """Points 1..H (the controller interpolates from the start state at rest to point 1)."""
        times = self.t_step * np.arange(1, len(self.positions))
        return JointTrajectoryData(
            tuple(joint_names), times, self.positions[1:], self.velocities[1:], self.accelerations[1:]
        )


class StepStatus(enum.Enum):
    """How the SQP at one t_step ended; the value is the message (or its start)."""

    FEASIBLE = "feasible"
    WARM_START_FEASIBLE = "the warm start is feasible"
    TIME_LIMIT = "planning time limit reached"
    GOAL_UNREACHABLE = "joint limits cannot reach the goal in this time"
    FRICTION_SLACK = "the linearised friction constraints need a slack of"
    NO_DESCENT = "no step lowers the constraint violation"
    STALLED = "constraint violation stalls at"
    CHECK_FAILS = "the 500 Hz check still fails after added constraint points"
    ITERATION_LIMIT = "no feasible point in"

    @property
    def feasible(self) -> bool:
        return self in (StepStatus.FEASIBLE, StepStatus.WARM_START_FEASIBLE)


@dataclasses.dataclass
class StepResult:
    """The SQP at one t_step: its status, the free accelerations u (K, 6) rad/s^2 when feasible,
    its work, and the 500 Hz check's minimum friction margin and normal acceleration (m/s^2)."""

    status: StepStatus
    message: str
    iterations: int = 0
    qp_solves: int = 0
    u: np.ndarray | None = None
    min_margin: float = math.inf
    min_normal: float = math.inf

    @property
    def feasible(self) -> bool:
        return self.status.feasible

    @classmethod
    def of(cls, status: StepStatus, iterations: int = 0, qp_solves: int = 0, detail: str = "") -> StepResult:
        """An infeasible (or unfinished) step; `detail` completes the status's message."""
        return cls(status, f"{status.value} {detail}" if detail else status.value, iterations, qp_solves)
