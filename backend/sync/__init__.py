"""Synchronising a trial's streams onto one clock, and manual overrides."""
