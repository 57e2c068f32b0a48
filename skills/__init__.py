"""Motion primitives and learned strategies; they reach arms only through the bus."""
