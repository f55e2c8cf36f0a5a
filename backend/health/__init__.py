"""Health of the deployment: database (and schema), broker, workers."""
