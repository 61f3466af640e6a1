"""The composition engine: :class:`~edmsim.engine.system.System` wires components by their
declarations and generates one compiled kernel per combination."""
