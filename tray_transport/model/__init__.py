"""The robot and what it carries: the UR arm description, its IK and kinematics, joint
trajectories as the controller runs them, joint-state checks, the transported objects.

Imports nothing of tray_transport but resources; no rclpy."""
