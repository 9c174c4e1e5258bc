"""The README's code blocks that use only the library run as written."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def _blocks(marker: str) -> list[str]:
    text = README.read_text()
    return [b for b in re.findall(r"```python\n(.*?)```", text, flags=re.S) if marker in b]


def test_planner_example_runs_and_says_what_its_comments_say(capsys):
    (code,) = _blocks("check_trajectory")
    ns: dict = {}
    exec(compile(code, "README.md (planner example)", "exec"), ns)
    plan, safe = ns["plan"], ns["safe"]
    assert plan.first_collision == 9 and plan.collides[9] and not plan.collides[:9].any()
    assert not safe.collides.any() and 0.0 < safe.risk <= 0.05
    printed = capsys.readouterr().out.splitlines()
    assert printed[1] == "9 1" and printed[2] == f"False {safe.risk:.3g}"
    assert f"{safe.risk:.3g}" in code  # the figure in the comment is the one printed


def test_hull_api_example_runs():
    (code,) = _blocks("collision_probability_bound(ego, car)")
    ns: dict = {}
    exec(compile(code, "README.md (hull API)", "exec"), ns)
    hull, car = ns["hull"], ns["car"]
    assert bool(hull.contains(car.corners())) and np.isfinite(hull.area)
