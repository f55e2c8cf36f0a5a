"""Fixtures of the problem tests."""

from __future__ import annotations

import pytest

from worker.ocp import mesh as mesh_module
from worker.proc import ForkedCall


@pytest.fixture
def forked_calls(monkeypatch) -> list[ForkedCall]:
    """The refinement loop's forked children (second start, mesh solved ahead), as made."""
    made: list[ForkedCall] = []

    class Recorded(ForkedCall):
        def __init__(self, fn) -> None:
            super().__init__(fn)
            made.append(self)

    monkeypatch.setattr(mesh_module, "ForkedCall", Recorded)
    return made
