"""The configured system: the blocks of the drive, the process, the run and the solver and
:class:`~edmsim.config.blocks.SystemParams` that holds them all (``blocks``), TOML in and out
(``toml``), the presets, the ``[base]``/``[start]`` tables of study specs (``spec_tables``) and
``--explain`` (``explain``)."""
