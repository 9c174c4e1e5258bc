"""sim_harness: a closed loop on highway-env that measures what confidence hulls cost a planner.

Modules, in the order data flows through an episode (every stage hands
``uncertain_objects.UncertainBoxes`` to the next; see ``docs/design.md``, harness data
flow):

- ``config``: typed, frozen settings with ``default_config()``.
- ``env_adapter``: the one module touching highway-env (its reflection to the road
  frame, docs/design.md).
- ``perception``: the ``Perception`` protocol; oracle and noise modes
  (``detector_perception``: a simulated 360-degree lidar scan through the detector).
- ``faults``: injected faults and the guard that turns them into safe braking.
- ``tracker``: constant-velocity Kalman filter, pure functions plus ``Tracker``.
- ``forecast``: tracks predicted over the horizon with ``uncertain_objects.predict``;
  ``forecast_model`` the fitted traffic forecast (longitudinal and lateral noise, a
  lane-change mixture; bundled fits in ``forecasts/``), ``forecast_fit`` the command
  that fits it on the simulator's own traffic.
- ``calibrate``: the detector-level calibrator, fitted on held-out frames;
  ``horizon_calibration`` the ``calibrated`` hull fitted on the tracks' forecasts, one
  calibrator per horizon step, and ``horizon_report`` its coverage report
  (``sim horizon``).
- ``scenarios``: the typed scenarios (cruise, dense, cut_in, braking_lead, aggressive)
  and their scripted events; ``latency``: the perception delay line.
- ``planner``, ``speed_qp``, ``controller``: candidates checked against the
  library's hulls (``uncertain_objects.confidence_hulls``, ``CollisionChecker``), the
  cvxpy speed QP and the tracking controller with the exact ego model;
  ``lattice`` the candidate set, ``risk_allocation`` the per-step levels of the
  horizon's chance constraint.
- ``conflict_log``, ``conflict_metrics``: per-candidate hull and true-future conflicts
  (missed-conflict and false-alarm rates).
- ``metrics``, ``episode``, ``sweep``, ``report``, ``video``: rows, sweeps, reports, GIFs.
- ``gym_env``: ``register_envs()`` registers ``UncertainHighway-v0``.
- ``cli``: the ``uncertain-objects sim`` command.
- ``errors``: the errors a setting raises before an episode starts.

Nothing heavy is imported here.
"""
