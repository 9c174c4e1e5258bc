"""Placeholder: replaced by its implementation (issue 2)."""


class Hull:
    def __init__(self, *a, **k):
        raise NotImplementedError("Hull")


def confidence_hull(*a, **k):
    raise NotImplementedError("confidence_hull")


def confidence_hulls(*a, **k):
    raise NotImplementedError("confidence_hulls")
