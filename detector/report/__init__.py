"""The evaluation report: the paper's analyses on cached detections, hull coverage,
figures and ``report.md`` (``uncertain-objects evaluate``).

Modules: :mod:`~detector.report.cache` (run a detector over a split once and keep
per-frame detections, ground truth, timing and AP), :mod:`~detector.report.analyses`
(the numbers: binned uncertainty statistics, matching rates, convergence in T),
:mod:`~detector.report.coverage` (hull coverage with Clopper-Pearson intervals),
:mod:`~detector.report.figures` (PNG figures), :mod:`~detector.report.markdown`
(``report.md``) and :mod:`~detector.report.cli` (the command). Only ``cache`` and
``cli`` touch torch, and only inside functions.
"""
