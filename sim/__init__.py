"""Simulation: airframe composition, the loop owner, the Pixhawk-like flight controller, state estimation."""
