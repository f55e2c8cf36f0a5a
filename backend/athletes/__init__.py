"""Athletes: anthropometrics, measured segments and per-side strength of a team's riders."""
