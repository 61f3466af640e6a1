"""Plant and process blocks as scalar compiled functions (equations of Lee et al. 2016)."""
