"""Placeholder: replaced by its implementation (issue 2)."""


def coverage_level(*a, **k):
    raise NotImplementedError("coverage_level")
