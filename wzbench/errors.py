"""One error type for bad user input: files, fields and arguments.

Every bad-input path in wzbench raises :class:`InputError`; the CLI turns it into one line on stderr and
exit code 2 (never a traceback).
"""
from __future__ import annotations


class InputError(ValueError):
    """Bad input: names the source (file or argument), the field and what is allowed."""

    def __init__(self, source: str, field: str, problem: str):
        self.source = str(source)
        self.field = str(field)
        self.problem = str(problem)
        super().__init__(f"{self.source}: {self.field}: {self.problem}")


class AgentFault(RuntimeError):
    """The agent misbehaved (raised, returned NaN or out-of-range control); scored as `Agent crashed`."""
