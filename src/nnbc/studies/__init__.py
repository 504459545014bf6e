"""Studies built on the simulation driver: scenario files, the paper experiments, the
divergence check, robustness studies and sweeps."""
