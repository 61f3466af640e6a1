"""Solver: the compiled kernel (``kernel``), its array layout (``layout``) and the driver."""
