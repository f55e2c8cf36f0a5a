"""Jobs: submission, the status lifecycle, sweeps, events and their stream."""
