"""Placeholder: replaced by its implementation (issue 2)."""


def predict(*a, **k):
    raise NotImplementedError("predict")
