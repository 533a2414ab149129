"""Physics of the tray: the inertial acceleration at the objects, the friction cone on it,
the tray's rigid motion, the static friction measurement.

Imports model and resources; no rclpy."""
