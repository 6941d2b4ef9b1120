"""Kinova Gen3 + Ability Hand: MJCF model, kinematics, fingertip IK and the grasp heuristic."""
