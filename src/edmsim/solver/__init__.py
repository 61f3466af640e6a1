"""Solver: the generic hybrid integrator (``hybrid``, written against the ``model``
interface), status codes (``status``) and the SciPy reference path (``reference``)."""
