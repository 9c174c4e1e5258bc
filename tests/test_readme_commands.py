"""The README tells the truth: every command block and Python snippet in README.md runs,
in order, in one scratch folder, at small sizes (in this process: ``cli.main`` for each
command, ``exec`` for each snippet, so torch and the rest are imported once).
``tests/test_readme.py`` checks what the library snippets print; this test runs them all.

Sizes are made small by appending options to a command (argparse keeps the last value
of an option given twice), each rule below with its reason; a rule that no longer
matches any README line fails the test, so the table cannot drift from the README. What
is not run is listed in ``NOT_RUN`` with the reason. ``make demo`` runs the commands of
the Makefile's ``demo`` recipe with the same rules, and its GIF is checked to carry the
frame delay of the policy frequency (the default ``--fps``).
"""

from __future__ import annotations

import contextlib
import io
import re
import shlex
from pathlib import Path

import pytest

from uncertain_objects import cli

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
MAKEFILE = ROOT / "Makefile"

# (regex a command line must match, options appended, why)
SMALL = [
    (r"^uncertain-objects synth --out data/synth_train\b", "--frames 4 --split 0.5 0.5 0 "
     "--resume", "4 frames (2 train, 2 val) instead of 3000; --resume keeps the frames an "
     "earlier block wrote"),
    (r"^uncertain-objects synth --out data/synth_val\b", "--frames 14 --resume",
     "14 frames give calibrate the >= 99 matched detections its p = 0.99 level needs"),
    (r"^uncertain-objects synth --out data/synth_test\b", "--frames 3 --resume",
     "3 test frames"),
    (r"^\s*uncertain-objects train\b", "--epochs 1 --batch-size 1 --crop 64 --val-every 1000 "
     "--val-frames 1 --max-minutes 1", "seconds of training instead of hours"),
    (r"^uncertain-objects train .*--out runs/baseline .*--epochs 8", "--resume",
     "the baseline the block above trained is picked up (its training is finished), not "
     "trained again"),
    (r"^uncertain-objects evaluate --", "--frames 2 --convergence-frames 1 --convergence-T "
     "1 2 --convergence-repeats 2 --timing-frames 1 --max-mc 20",
     "2 frames and a two-point T study"),
    (r"^uncertain-objects calibrate .*--model runs/l1_dropout/best\.pt", "--frames 2",
     "a model trained for seconds finds too few objects: the command must refuse cleanly "
     "(EXPECTED_REFUSALS), here on 2 frames"),
    (r"^uncertain-objects sim\b", "--episodes 1 --duration 1.4 --vehicles 4",
     "one 1.4-second episode (7 planning steps) per setting"),
    (r"--backend ray\b", "--backend process --p 0.95", "Ray's start-up takes tens of seconds "
     "on two cores, so the sweep runs on the process pool, at one level (10 settings "
     "instead of 28)"),
    (r"^uncertain-objects hull-demo\b", "--n-fresh 2000", "2000 sampled footprints per "
     "object for the measured coverage instead of 20000"),
]

# Plain text replacements in a block: (old, new, why)
REPLACE = [
    ("for c in l1_dropout dropout_head aleatoric_l1 conv_dropout aleatoric_l2 aleatoric_cls;",
     "for c in l1_dropout;", "one of the six fine-tunings (the command is the same for "
     "each); the calibration below uses it"),
]

# Commands that must fail, with the one-line message they must give.
EXPECTED_REFUSALS = [
    (r"^uncertain-objects calibrate .*--model runs/l1_dropout/best\.pt",
     r"calibrate: error: only n=\d+ matched detections .* needs n >= 99; use more frames"),
]

NOT_RUN = {
    "make test": "the test suite itself, this test included",
    "make bench": "benchmarks/: speed ratios printed from one run, minutes long; nothing "
                  "in the README rests on running it here",
    "make docs": "pdoc over the three packages (about a minute on two cores); it runs no "
                 "project command, only reads the docstrings",
}


def _blocks(text: str) -> list[tuple[str, str]]:
    """Fenced blocks as (language, body)."""
    return [(m.group(1), m.group(2)) for m in
            re.finditer(r"^```(\w*)\n(.*?)^```", text, flags=re.S | re.M)]


def _statements(body: str) -> list[str]:
    """Shell statements of a block: continuation lines joined, comment lines dropped, a
    for loop kept whole."""
    out: list[str] = []
    loop: list[str] = []
    for ln in body.replace("\\\n", " ").splitlines():
        if not ln.strip() or ln.lstrip().startswith("#"):
            continue
        if loop or ln.lstrip().startswith("for "):
            loop.append(ln)
            if ln.strip() == "done":
                out.append("\n".join(loop))
                loop = []
            continue
        out.append(ln)
    assert not loop, f"unterminated for loop in {body!r}"
    return out


def _small(stmt: str, used: set) -> str:
    """``stmt`` with the SMALL rules applied to each of its command lines."""
    out = []
    for line in stmt.splitlines():
        code, sep, comment = line.partition("  #")
        indent = re.match(r"\s*", code).group(0)
        code = indent + " ".join(code.split())
        for k, (pattern, extra, _why) in enumerate(SMALL):
            if re.search(pattern, code):
                code += " " + extra
                used.add(("small", k))
        out.append(code + (sep + comment if sep else ""))
    return "\n".join(out)


def _demo_statements() -> list[str]:
    """The commands of the Makefile's ``demo`` recipe, with $(BIN)/ and $(DEMO_OUT)."""
    text = MAKEFILE.read_text().replace("\\\n", " ")
    recipe = re.search(r"^demo:.*?\n((?:\t.*\n)+)", text, flags=re.M)
    assert recipe, "no demo recipe in the Makefile"
    out = []
    for ln in recipe.group(1).splitlines():
        ln = " ".join(ln.split())
        if ln.startswith("@echo"):
            continue
        out.append(ln.replace("$(BIN)/", "").replace("$(DEMO_OUT)", "demo_out"))
    return out


def _plan() -> tuple[list[tuple[str, str]], set]:
    """Every README block as a list of (kind, text) steps: ``sh`` statements, ``py``
    snippets, ``demo`` (the check after the Makefile recipe); the set of rules used."""
    used: set = set()
    steps: list[tuple[str, str]] = []
    for lang, body in _blocks(README.read_text()):
        for k, (old, new, _why) in enumerate(REPLACE):
            if old in body:
                body = body.replace(old, new)
                used.add(("replace", k))
        if lang == "python":
            steps.append(("py", body))
            continue
        assert lang == "bash", f"a README block in {lang!r}: run it here or list it"
        for stmt in _statements(body):
            word = stmt.split("#")[0].strip()
            if word in NOT_RUN:
                used.add(("not_run", word))
            elif word == "make demo":
                steps += [("sh", _small(s, used)) for s in _demo_statements()]
                steps.append(("demo", ""))
            else:
                assert stmt.lstrip().startswith(("uncertain-objects ", "for ")), \
                    f"a README command this test does not know how to run: {stmt!r}"
                steps.append(("sh", _small(stmt, used)))
    return steps, used


def _commands(stmt: str) -> list[list[str]]:
    """The ``uncertain-objects`` argv lists of a statement; a ``for VAR in WORDS; do ...
    done`` loop is unrolled."""
    loop = re.fullmatch(r"\s*for (\w+) in ([^;]*); do\n(.*)\n\s*done\s*", stmt, flags=re.S)
    if loop:
        var, words, body = loop.groups()
        return [argv for w in words.split()
                for line in body.replace(f"${{{var}}}", w).replace(f"${var}", w).splitlines()
                for argv in _commands(line)]
    assert "$" not in stmt, f"a shell variable this test cannot expand: {stmt!r}"
    argv = shlex.split(stmt, comments=True)
    assert argv and argv[0] == "uncertain-objects", f"not a command: {stmt!r}"
    return [argv[1:]]


def test_every_block_is_run_or_listed_and_every_rule_matches():
    steps, used = _plan()
    assert sum(k == "py" for k, _ in steps) >= 2 and sum(k == "sh" for k, _ in steps) >= 15
    for k, (pattern, _extra, _why) in enumerate(SMALL):
        assert ("small", k) in used, f"SMALL rule {pattern!r} matches no README command"
    for k, (old, _new, _why) in enumerate(REPLACE):
        assert ("replace", k) in used, f"REPLACE {old!r} matches no README block"
    for word in NOT_RUN:
        assert ("not_run", word) in used, f"NOT_RUN {word!r} is not in the README"
    commands = [argv for k, t in steps if k == "sh" for argv in _commands(t)]
    names = {argv[0] for argv in commands}
    assert names >= {"hull-demo", "synth", "gridmap", "train", "detect", "evaluate-ap",
                     "calibrate", "evaluate", "sim"}, names
    for pattern, _msg in EXPECTED_REFUSALS:
        assert any(re.search(pattern, t) for k, t in steps if k == "sh"), pattern


def _gif_delays(path: Path) -> list[int]:
    from PIL import Image

    with Image.open(path) as im:
        delays = []
        for k in range(im.n_frames):
            im.seek(k)
            delays.append(im.info["duration"])
    return delays


def _run_command(argv: list[str]) -> tuple[int, str]:
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        code = cli.main(argv)
    return code, err.getvalue()


@pytest.mark.slow
def test_readme_runs(tmp_path, monkeypatch):
    steps, _ = _plan()
    monkeypatch.chdir(tmp_path)
    for kind, text in steps:
        if kind == "demo":
            delays = _gif_delays(tmp_path / "demo_out" / "episode" / "episode.gif")
            # the demo's sim plans at 5 Hz and --fps defaults to it: 200 ms a frame
            assert delays and set(delays) == {200}, delays
            assert (tmp_path / "demo_out" / "hulls.png").is_file()
            assert (tmp_path / "demo_out" / "sweep" / "report.md").is_file()
            continue
        if kind == "py":
            exec(compile(text, "README.md snippet", "exec"), {"__name__": "__readme__"})
            continue
        refusal = next((msg for pattern, msg in EXPECTED_REFUSALS if re.search(pattern, text)),
                       None)
        for argv in _commands(text):
            code, err = _run_command(argv)
            if refusal is not None:
                assert code == 2 and re.search(refusal, err), (argv, err[-2000:])
                assert "Traceback" not in err
                continue
            assert code == 0, f"README command failed: {argv}\n{err[-3000:]}"
    assert (tmp_path / "report" / "report.md").is_file()
    assert (tmp_path / "calib.json").is_file() and (tmp_path / "ap.json").is_file()
    assert _gif_delays(tmp_path / "out" / "joint" / "episode.gif")
