"""EDM process models: the averaged process of eqs. (5)-(7) (``average``)."""
