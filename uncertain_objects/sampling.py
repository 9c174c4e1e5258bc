"""Placeholder: replaced by its implementation (issue 2)."""


def sample_footprints(*a, **k):
    raise NotImplementedError("sample_footprints")
