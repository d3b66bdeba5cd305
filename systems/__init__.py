"""Drake systems and the mathematics of the path-tracking controller."""
