"""Process helpers shared by the supervisor (`startlab up`) and the solver's JIT cache; no
third-party imports (the API process imports this too)."""

from __future__ import annotations

import os


def pid_alive(pid: int) -> bool:
    """True if a process with this pid exists (also when it belongs to another user)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True
