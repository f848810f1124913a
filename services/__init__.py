"""Zenoh daemons: the world service and the planner service, and their wire messages."""
