"""Placeholder: replaced by its implementation (issue 2)."""


def entropy(*a, **k):
    raise NotImplementedError("entropy")


def multiplicative_std(*a, **k):
    raise NotImplementedError("multiplicative_std")


def total_variance(*a, **k):
    raise NotImplementedError("total_variance")
