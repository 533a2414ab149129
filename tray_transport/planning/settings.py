"""The planner's settings: one dataclass, the one list planner_node declares its ROS parameters from.

Each field's metadata carries its description (with the unit in words), its unit ("" for a
count or a ratio) and its closed range (low, high; None: unbounded). planner_node gives the
description and range to the parameter's descriptor; construction checks the range
(ValueError). config/planner.yaml only overrides these defaults.
"""

from __future__ import annotations

import dataclasses

from tray_transport.physics.friction import LIFT_OFF_EPSILON


def _setting(default, description: str, unit: str = "", low=None, high=None):
    """A PlannerSettings field: its default, what it means, its unit and its closed range."""
    return dataclasses.field(default=default, metadata={"description": description, "unit": unit, "range": (low, high)})


@dataclasses.dataclass
class PlannerSettings:
    """The planner's parameters (see the module docstring for the metadata of each field)."""

    # The trajectory and the limits.
    horizon: int = _setting(32, "H, steps of the trajectory (the paper: 32)", "", 4, 256)
    acceleration_limit: float = _setting(10.0, "Joint acceleration limit, rad/s^2 (every joint)", "rad/s^2", 1e-2, 1e3)
    jerk_limit: float = _setting(100.0, "Joint jerk limit, rad/s^3 (every joint)", "rad/s^3", 1e-1, 1e5)
    velocity_scale: float = _setting(
        1.0, "Fraction of the URDF joint velocity limits used (pi rad/s on a UR5e)", "", 1e-2, 1.0
    )
    # The t_step search.
    initial_t_step: float = _setting(0.25, "Upper end of the t_step search, s (the paper: 0.25)", "s", 1e-3, 10.0)
    t_step_tolerance: float = _setting(
        50e-6, "The search stops when its t_step bracket is narrower than this, s", "s", 1e-7, 0.1
    )
    max_planning_time: float = _setting(
        10.0,
        "Planning time limit, s: then the best feasible trajectory found is returned, flagged not time-optimal",
        "s",
        1e-3,
        3600.0,
    )
    # The friction constraints.
    interior_points: int = _setting(1, "Friction constraint points inside every step", "", 0, 16)
    friction_buffer: float = _setting(
        0.02, "The linearised cone asks for at least this margin, m/s^2", "m/s^2", 0.0, 1.0
    )
    lift_off_epsilon: float = _setting(
        LIFT_OFF_EPSILON, "Lower bound on the normal acceleration a.n, m/s^2", "m/s^2", 0.0, 9.0
    )
    # The SQP at one t_step.
    penalty: float = _setting(
        1e2, "Exact-penalty weight rho on the shared friction slack, per m/s^2", "1/(m/s^2)", 1e-3, 1e6
    )
    proximal_weight: float = _setting(
        1.0, "Weight of the proximal term ||(u - u_k) / a_max||^2 + kappa ||q - q_k||^2, and its floor", "", 1e-6, 1e6
    )
    proximal_shrink: float = _setting(
        0.5, "Factor of the proximal weight after a full QP step was accepted", "", 1e-2, 1.0
    )
    proximal_growth: float = _setting(
        1.5, "After a step shortened to fraction f the proximal weight grows by proximal_growth / f", "", 1.0, 100.0
    )
    proximal_failure_growth: float = _setting(
        10.0, "Factor of the proximal weight after a failed QP or a QP step no fraction of which helps", "", 1.0, 1e3
    )
    position_proximal_weight: float = _setting(
        10.0, "kappa: proximal weight of waypoint position changes, per rad^2", "1/rad^2", 0.0, 1e6
    )
    max_sqp_iterations: int = _setting(
        15,
        "SQP iterations allowed at one t_step (25 finds up to 2 % shorter durations at 1.5-3x the time)",
        "",
        1,
        1000,
    )
    qp_attempts: int = _setting(
        3, "QPs one SQP iteration may try, the proximal weight grown after each that fails", "", 1, 100
    )
    search_jerk_weight: float = _setting(
        1.0, "Jerk cost weight while searching t_step (0: feasibility only)", "", 0.0, 1e3
    )
    polish_iterations: int = _setting(8, "Jerk-minimising SQP iterations at the final t_step", "", 0, 1000)
    line_search_fractions: tuple[float, ...] = _setting(
        (1.0, 0.5, 0.25, 0.125), "Fractions of the QP step the line search tries in turn, each in (0, 1]"
    )
    # When a t_step is judged infeasible.
    infeasible_slack_iterations: int = _setting(
        2, "QPs in a row needing more than infeasible_slack_buffers of slack: the t_step is infeasible", "", 1, 100
    )
    infeasible_slack_buffers: float = _setting(
        1.0, "That slack, in friction buffers (more: the cone fails at zero margin)", "", 0.0, 1e3
    )
    infeasible_slack_at_once: float = _setting(
        10.0, "One QP needing more than this many friction buffers of slack: the t_step is infeasible", "", 0.0, 1e4
    )
    stall_iterations: int = _setting(
        5, "The violation stalls when it is above stall_ratio times its value this many SQP iterations ago", "", 1, 100
    )
    stall_ratio: float = _setting(
        0.9, "A violation above this fraction of the one stall_iterations ago stalls the SQP", "", 0.0, 1.0
    )
    # The 500 Hz verification.
    max_verification_rounds: int = _setting(4, "500 Hz checks that may add constraint points, per t_step", "", 0, 100)
    check_rate: float = _setting(
        500.0, "Rate of the final check of the executed motion, Hz (the controller's)", "Hz", 50.0, 1e5
    )
    # The QPs.
    qp_eps_abs: float = _setting(1e-5, "ProxSuite's absolute tolerance (rows carry 1e-3 margins)", "", 1e-12, 1e-2)
    qp_max_iterations: int = _setting(
        100,
        "ProxSuite's iteration limit per QP, a failed QP when reached (converged QPs take <= 55; those that reach "
        "100 run on to 1000 and fail all the same)",
        "",
        1,
        100000,
    )
    qp_equilibration_iterations: int = _setting(
        5, "ProxSuite's Ruiz equilibration passes per QP (1 and 10 made some unconstrained QPs 3x slower)", "", 0, 100
    )
    working_band: float = _setting(
        0.15, "QP rows this close to their bound (in their unit) enter the working set", "", 0.0, 1e3
    )
    working_set_rounds: int = _setting(
        6, "QPs per linearisation that may grow the working set by the rows the last one violated", "", 1, 100
    )
    friction_band_unit: float = _setting(
        1.0, "Unit of the friction rows' slack for the working band, m/s^2", "m/s^2", 1e-6, 1e6
    )

    def __post_init__(self):
        for field in dataclasses.fields(self):
            value = getattr(self, field.name)
            low, high = field.metadata["range"]
            if (low is not None and not value >= low) or (high is not None and not value <= high):
                raise ValueError(f"planner setting {field.name} = {value} is outside [{low}, {high}]")
        self.line_search_fractions = tuple(float(f) for f in self.line_search_fractions)
        if not self.line_search_fractions or not all(0.0 < f <= 1.0 for f in self.line_search_fractions):
            raise ValueError(f"line_search_fractions must be fractions in (0, 1], got {self.line_search_fractions}")
