"""The settings contract: what a job may ask of the solver, as pydantic models.

CasADi-free, so the API, the worker and the CLI import the same definitions and refuse the
same requests (issue 13).
"""
