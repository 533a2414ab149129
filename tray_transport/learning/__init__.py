"""Learning alpha from heard slips: the alpha model, the slip event log it is trained on, the
intake of learned friction models for the planner.

Imports model, physics, data and resources; no rclpy."""
