"""Planning a transport: the time-optimising SQP planner, the request checks that build its
problem.

Imports model, physics and resources; no rclpy."""
