"""What every parameter block is made of: the block base with its checked fields
(``block``), the documentation of each field (unit, meaning, typical range, source: ``info``)
and the display units (``units``). Components declare their blocks on this base."""
