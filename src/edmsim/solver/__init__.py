"""Solver: the generic hybrid integrator (``hybrid``, written against the ``model``
interface), the step-response metrics it computes as it goes (``metrics``), status codes
(``status``) and the SciPy reference path (``reference``)."""
