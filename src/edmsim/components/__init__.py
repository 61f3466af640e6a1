"""Components of the EDM servo system, each a module with its declaration and its compiled
functions (see :mod:`edmsim.components.base`)."""
