"""Planning a transport: the time-optimising SQP planner, the request checks that build its problem.

Modules, along the planner's seams:
- settings: PlannerSettings, every parameter with its description, unit and range;
- problem: TransportProblem, PlanResult and the outcomes (PlanOutcome, StepStatus);
- grid: the affine maps from the free accelerations to the states at any time;
- constraints: the joint-space and linearised friction rows at one t_step;
- working_set_qp: the warm-started ProxSuite QP on a working set of rows;
- fixed_step_sqp: the SQP at one t_step, and the jerk polish;
- verification: the 500 Hz check of the executed motion;
- time_search: TransportPlanner, the t_step search;
- request: a /plan_transport request checked and turned into a TransportProblem.

Imports model, physics and resources; no rclpy.
"""

from tray_transport.planning.problem import PlanOutcome, PlanResult, TransportProblem
from tray_transport.planning.settings import PlannerSettings
from tray_transport.planning.time_search import TransportPlanner

__all__ = ["PlanOutcome", "PlanResult", "PlannerSettings", "TransportPlanner", "TransportProblem"]
