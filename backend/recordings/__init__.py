"""Recordings: device files uploaded verbatim, parsed into streams on the device clock."""
