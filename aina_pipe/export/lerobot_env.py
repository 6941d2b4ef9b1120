"""LeRobot's own venv and the writer subprocess that runs in it.

LeRobot 0.4.4 pins torch, rerun, OpenCV and packaging below what ``.venv`` holds, so it lives in a
venv of its own, ``.venv-lerobot`` beside this checkout, built from ``requirements-lerobot.txt`` by
``make lerobot-venv`` (``make export`` and the export test build it on demand). The venv's
``.installed`` stamp holds the sha256 of the requirements file it was built from: a venv built
from other pins is reported as stale, not used.
"""
from __future__ import annotations

import contextlib
import hashlib
import json
import os
import re
import subprocess
import tempfile
from pathlib import Path
from typing import Iterable

CHECKOUT = Path(__file__).resolve().parents[2]
REQUIREMENTS = "requirements-lerobot.txt"
VENV = ".venv-lerobot"
STAMP = ".installed"


class LeRobotUnavailable(RuntimeError):
    """The LeRobot venv is missing or stale (the message says how to build it)."""


def requirements_sha256(checkout: Path = CHECKOUT) -> str:
    return hashlib.sha256((checkout / REQUIREMENTS).read_bytes()).hexdigest()


def lerobot_python(checkout: Path = CHECKOUT) -> Path:
    """The LeRobot venv's interpreter; :class:`LeRobotUnavailable` when the venv is missing or was
    built from other pins than ``requirements-lerobot.txt``'s."""
    venv = checkout / VENV
    python, stamp = venv / "bin" / "python", venv / STAMP
    how = f"build it with `make lerobot-venv` in {checkout} (LeRobot's pinned venv, ~7 GB; `make export` builds it too)"
    if not python.exists() or not stamp.exists():
        raise LeRobotUnavailable(f"no LeRobot venv at {venv}: {how}")
    if stamp.read_text().split()[:1] != [requirements_sha256(checkout)]:
        raise LeRobotUnavailable(f"the LeRobot venv at {venv} was built from other pins than {REQUIREMENTS}: "
                                 f"re{how[1:]}")
    return python


def write_dataset(spec: dict, episodes: Iterable[tuple[dict, dict]], *, checkout: Path = CHECKOUT) -> dict:
    """Write one LeRobot dataset with :mod:`aina_pipe.export.lerobot_writer` in the LeRobot venv.

    ``spec``: repo_id, root (must not exist yet), fps, robot_type, features (LeRobot's feature
    dicts), vcodec (optional). ``episodes``: (message, arrays) pairs, message = task, length, blank (video
    features without frames here), metadata (JSON-able scalars); arrays = {feature: (T, ...)}.
    Streams them to the writer one episode at a time and returns its summary (episodes, frames,
    root); a writer that fails raises RuntimeError with the last lines of its output."""
    from aina_pipe.export.wire import send_array, send_message

    python = lerobot_python(checkout)
    with tempfile.TemporaryDirectory(prefix="aina-lerobot-") as tmp, tempfile.TemporaryFile() as out, \
            tempfile.TemporaryFile() as err:
        env = _env(checkout, HF_DATASETS_CACHE=tmp)
        proc = subprocess.Popen([str(python), "-m", "aina_pipe.export.lerobot_writer"], stdin=subprocess.PIPE,
                                stdout=out, stderr=err, env=env, cwd=str(checkout))
        try:
            send_message(proc.stdin, spec)
            for message, arrays in episodes:
                send_message(proc.stdin, {**message, "arrays": list(arrays)})
                for a in arrays.values():
                    send_array(proc.stdin, a)
            send_message(proc.stdin, {"end": True})
        except BrokenPipeError:
            pass  # the writer stopped early: its stderr says why
        except BaseException:
            proc.kill()  # our side failed (a bad recording): the writer would wait for input forever
            raise
        finally:
            with contextlib.suppress(BrokenPipeError):
                proc.stdin.close()
            rc = proc.wait()
        out.seek(0)
        err.seek(0)
        lines = out.read().decode(errors="replace").strip().splitlines()
        if rc != 0 or not lines:
            raise RuntimeError(f"the LeRobot writer of {spec['repo_id']} exited {rc}: "
                               f"{last_error(err.read().decode(errors='replace'))}")
    return json.loads(lines[-1])


def last_error(stderr: str) -> str:
    """The line of ``stderr`` that says what failed: the last exception line (``XError: …``), else
    the last line (the encoder's chatter and the traceback's frames are left out)."""
    lines = [ln.strip() for ln in stderr.splitlines() if ln.strip()]
    errors = [ln for ln in lines if re.match(r"^[\w.]*(Error|Exception|Exit)\b.*:", ln)]
    return (errors or lines or ["no output"])[-1]


def run_in_lerobot(code: str, *args: str, checkout: Path = CHECKOUT, timeout: float = 600) -> subprocess.CompletedProcess:
    """Run Python ``code`` in the LeRobot venv (``sys.argv[1:]`` = ``args``), output captured."""
    return subprocess.run([str(lerobot_python(checkout)), "-c", code, *args], capture_output=True, text=True,
                          env=_env(checkout), timeout=timeout, cwd=str(checkout))


def _env(checkout: Path, **extra: str) -> dict:
    """The LeRobot venv's environment: this checkout importable (the writer and the wire format),
    the Hugging Face hub offline (nothing is downloaded)."""
    return {**os.environ, "PYTHONPATH": str(checkout), "HF_HUB_OFFLINE": "1", **extra}


def export_dataset(out, name: str, features: dict, fps: int, episodes: Iterable[tuple[dict, dict]], *,
                   robot_type: str, vcodec: str | None = None) -> None:
    """A stage's LeRobot dataset ``aina/<name>`` written into its entry's ``lerobot/<name>`` folder
    (LeRobot v3: meta/, data/, videos/), and the entry's attrs saying how to load it; ``vcodec``:
    the video codec (None: LeRobot's default)."""
    folder = out.files("lerobot")
    summary = write_dataset({"repo_id": f"aina/{name}", "root": str(folder / name), "fps": int(fps),
                             "robot_type": robot_type, "features": features,
                             **({"vcodec": vcodec} if vcodec else {})}, episodes)
    out.set_attrs(repo_id=f"aina/{name}", dataset=f"lerobot/{name}", episodes=summary["episodes"],
                  frames=summary["frames"], fps=int(fps), features={k: v["shape"] for k, v in features.items()},
                  codebase="lerobot (requirements-lerobot.txt)")
