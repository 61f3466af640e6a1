"""Controllers: each is its own module with its parameter block and its component."""
