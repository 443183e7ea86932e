"""Simulation: airframe composition, the loop owner, the Pixhawk-like flight controller, state
estimation, scenes and missions as typed objects."""
