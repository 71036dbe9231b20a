"""``gears bench``: the native engine against Python and solve_ivp, the coupled grinder's
start-up, and how the cost scales (``suite``)."""
