"""The checker: rules over syntax nodes producing the checked model and diagnostics."""

from amp_dsl.lang.checker.skill import Override, UsageError, check

__all__ = ["Override", "UsageError", "check"]
