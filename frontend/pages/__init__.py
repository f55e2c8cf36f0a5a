"""The page routes of the coach's dashboard, one module per part of the story: login,
athletes, sessions and trials, simulations, results. They call the same services as the
REST API (one code path, one team scoping), never the API over HTTP."""
