"""The embedded default: `startlab up` supervisor, embedded Redis, demo data."""
