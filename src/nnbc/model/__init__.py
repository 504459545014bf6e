"""The actuator model: the Hammerstein-Wiener plant, model files, the lead design, drift
and fault models."""
