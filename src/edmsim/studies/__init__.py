"""Studies on top of simulation: sweeps, tuning, fitting, controller comparison and the
machining benchmark, the linear-against-nonlinear comparison, linearisation and the
pulse-level analysis."""
