"""Placeholder: replaced by its implementation (issue 2)."""


class UncertainBox:
    def __init__(self, *a, **k):
        raise NotImplementedError("UncertainBox")


class UncertainBoxes:
    def __init__(self, *a, **k):
        raise NotImplementedError("UncertainBoxes")
