"""Simulation: the runner and callback installation, the compiled callback, the ODE reference, disturbances, logs."""
