"""Human-driver models: IDM, MOBIL, neighbour search and driver traits (pure, vectorized)."""
