"""Simulation: MuJoCo task scenes, the human-hand model, the recording simulator and the robot model.

Kept import-free on purpose: ``import aina_pipe.sim`` must not pull MuJoCo or trimesh;
submodules import their heavy libraries themselves.
"""
