"""A trial's measured signals, and simulation vs measurement on total crank angle."""
