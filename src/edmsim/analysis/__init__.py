"""Analysis on top of simulation: controller tuning (``tune``), the controller comparison
(``compare``) and python-control interop (``linearize``)."""
