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
- ``forecast``: tracks predicted over the horizon with ``uncertain_objects.predict``.
- ``calibrate``: the ``calibrated`` hull's calibrator, fitted on held-out noise frames.
- ``planner``, ``speed_qp``, ``controller``: candidates checked against the
  library's hulls (``uncertain_objects.confidence_hulls``, ``CollisionChecker``), the
  cvxpy speed QP and the tracking controller with the exact ego model.
- ``metrics``, ``episode``, ``sweep``, ``report``, ``video``: rows, sweeps, reports, GIFs.
- ``gym_env``: ``register_envs()`` registers ``UncertainHighway-v0``.
- ``cli``: the ``uncertain-objects sim`` command.
- ``errors``: the errors a setting raises before an episode starts.

Nothing heavy is imported here.
"""
