"""Analysis on top of simulation: controller tuning (``tune``)."""
