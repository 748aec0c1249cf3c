"""User-facing errors: one line naming the file, field or option and the valid choices."""


class AvosError(Exception):
    """An error the user can fix; the CLI prints it on one line and exits non-zero."""


class BudgetExceeded(Exception):
    """Raised by an LLM when the run's budget (cost or calls) is used up: the run stops cleanly."""
