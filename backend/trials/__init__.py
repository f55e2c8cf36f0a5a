"""Training sessions and their trials (a standing start, an ergometer sprint)."""
