"""aina-pipe: smart-glasses recordings to dexterous robot-hand policies (AINA).

Importing the package stays cheap and pulls no domain module into any stage's code
fingerprint: the public API (``aina_pipe.open_dataset``) is loaded on first use.

MuJoCo reads ``MUJOCO_GL`` once, at its first import, and every module that renders needs an
offscreen context: headless EGL is the default here on Linux, set before any submodule can import
MuJoCo (a worker that first imports MuJoCo for kinematics, then renders, would otherwise get no
OpenGL platform).  Set ``MUJOCO_GL`` yourself (``glfw``, ``osmesa``) to choose another.
"""
import os
import sys

if sys.platform.startswith("linux"):  # MuJoCo accepts egl on Linux only
    os.environ.setdefault("MUJOCO_GL", "egl")


def __getattr__(name: str):
    if name == "open_dataset":
        from aina_pipe.dataset.api import open_dataset

        return open_dataset
    raise AttributeError(f"module 'aina_pipe' has no attribute {name!r}")
