"""sim_harness: a closed loop on highway-env that measures what confidence hulls cost a planner.

Modules, in the order data flows through an episode:

- ``config``: typed, frozen settings with ``default_config()``.
- ``env_adapter``: the one module touching highway-env (frame reflection to DESIGN.md's).
- ``perception``: the ``Perception`` protocol; oracle and noise modes
  (``detector_perception``: a simulated 360-degree lidar scan through the detector).
- ``faults``: injected faults and the guard that turns them into safe braking.
- ``tracker``: constant-velocity Kalman filter, pure functions plus ``Tracker``.
- ``forecast``: tracks predicted over the horizon with ``uncertain_objects.predict``.
- ``calibrate``: the ``calibrated`` hull, fitted on held-out noise frames.
- ``hulls``, ``planner``, ``speed_qp``, ``controller``: hulls, FCL-checked candidates,
  the cvxpy speed QP and the tracking controller with the exact ego model.
- ``metrics``, ``episode``, ``sweep``, ``report``, ``video``: rows, sweeps, reports, GIFs.
- ``gym_env``: ``register_envs()`` registers ``UncertainHighway-v0``.
- ``cli``: the ``uncertain-objects sim`` command.

Nothing heavy is imported here.
"""
