"""A problem found in a submission file (code, message, examples) and the error that lists them all."""

from __future__ import annotations

from dataclasses import dataclass, field

from sixdtg.errors import InputError


@dataclass
class Problem:
    code: str
    message: str
    examples: list = field(default_factory=list)
    count: int = 1

    def __str__(self):
        ex = f" (e.g. {', '.join(map(str, self.examples[:5]))})" if self.examples else ""
        n = f" [{self.count}]" if self.count > 1 else ""
        return f"{self.code} {self.message}{n}{ex}"


class ValidationError(InputError):
    """A predictions file with problems; ``.problems`` lists them all."""

    def __init__(self, path, problems: list[Problem]):
        self.problems = problems
        lines = "\n".join(f"  {p}" for p in problems)
        super().__init__(f"{path}: {len(problems)} problem(s) in the predictions file:\n{lines}")
