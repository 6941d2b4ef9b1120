"""Closed-loop evaluation: fingertip policies rolled out on the Kinova Gen3 + Ability Hand in MuJoCo.

- :mod:`.rollout` — :func:`~.rollout.run_episode` (one seeded episode: scene + robot, oracle
  object points, receding horizon or temporal ensembling, grasp heuristic, IK, physics),
  :class:`~.rollout.RolloutConfig`, :class:`~.rollout.RolloutResult`;
- :mod:`.evaluate` — :func:`~.evaluate.evaluate_policy` (success k/n with a Wilson interval);
- :mod:`.replay` — the scripted replay of an in-scene demo retargeted to the robot hand, and
  the "do nothing" baseline;
- :mod:`.video` — mp4 videos of rollouts and Rerun logging.

Everything is in the robot base frame, metres, radians.  Importing this package imports nothing
heavy; the modules import MuJoCo, mink and the scenes when they run.
"""
