"""Placeholder: replaced by its implementation (issue 2)."""


class CollisionProbability:
    def __init__(self, *a, **k):
        raise NotImplementedError("CollisionProbability")


def collision_probability(*a, **k):
    raise NotImplementedError("collision_probability")


def collision_probability_bound(*a, **k):
    raise NotImplementedError("collision_probability_bound")


def risk_bound(*a, **k):
    raise NotImplementedError("risk_bound")
