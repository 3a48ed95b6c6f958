"""Execution of a plan, no rclpy: schedule, energy buffer, stamped samples, pose gating."""
