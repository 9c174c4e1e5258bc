"""Placeholder: replaced by its implementation (issue 2)."""


class CollisionChecker:
    def __init__(self, *a, **k):
        raise NotImplementedError("CollisionChecker")


def collides(*a, **k):
    raise NotImplementedError("collides")


def distance(*a, **k):
    raise NotImplementedError("distance")
