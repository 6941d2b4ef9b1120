"""Bad-input probes: a user mistake gets a message that names the file, parameter, value or URL,
a non-zero exit where nothing could be done, no traceback, and nothing already cached is lost."""
from __future__ import annotations

import socket
import threading
import time

from sandbox import Sandbox, has_traceback


def _blackhole() -> tuple[list[socket.socket], int]:
    """A loopback port that accepts connections into a full backlog and never answers:
    the listening socket and the fillers of its backlog (close them all to end it)."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(0)
    fillers = []
    for _ in range(8):  # fill the backlog so further connects hang
        c = socket.socket()
        c.setblocking(False)
        c.connect_ex(srv.getsockname())
        fillers.append(c)
    return [srv, *fillers], srv.getsockname()[1]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _write(rel: str, text: str):
    def prepare(sb: Sandbox) -> None:
        (sb.root / rel).parent.mkdir(parents=True, exist_ok=True)
        (sb.root / rel).write_text(text)
    return prepare


def _replace(rel: str, old: str, new: str):
    def prepare(sb: Sandbox) -> None:
        p = sb.root / rel
        p.write_text(p.read_text().replace(old, new))
    return prepare


def case(argv, names: tuple[str, ...], *, rc: str = "nonzero", prepare=None, secret: str | None = None,
         max_s: float | None = None, max_lines: int | None = None, shell: str | None = None):
    """A probe running `aina ARGV` (or a shell line) that expects a message naming every one of `names`."""
    def probe(sb: Sandbox, reference) -> dict:
        before = sb.intact()
        if prepare:
            prepare(sb)
        hole, port = _blackhole() if any("{hole}" in a for a in argv) else (None, 0)
        args = [a.format(root=sb.root, free=_free_port(), hole=port) for a in argv]
        t0 = time.time()
        proc = sb.shell(shell) if shell else sb.aina(*args, timeout=120)
        took = time.time() - t0
        for sock in hole or ():
            sock.close()
        text = proc.stdout + proc.stderr
        problems = []
        if rc == "nonzero" and proc.returncode == 0:
            problems.append("exit 0")
        if rc == "zero" and proc.returncode != 0:
            problems.append(f"exit {proc.returncode}")
        missing = [n.format(root=sb.root) for n in names if n.format(root=sb.root) not in text]
        if missing:
            problems.append(f"message does not name {missing}")
        if secret:
            stored = [p for p in sb.root.rglob("*") if p.is_file() and secret.encode() in p.read_bytes()]
            if secret in text or stored:
                problems.append(f"the secret is printed or stored ({len(stored)} file(s))")
        if max_s is not None and took > max_s:
            problems.append(f"took {took:.1f} s (> {max_s} s)")
        lines = len(proc.stderr.strip().splitlines())
        if max_lines is not None and lines > max_lines:
            problems.append(f"{lines} lines on stderr")
        tb = has_traceback(proc.stdout, proc.stderr)
        lost = len(before - sb.intact())
        ok = not problems and not tb and not lost
        first = (proc.stderr.strip() or proc.stdout.strip()).splitlines()[:1]
        return {"survived": ok, "lost": lost, "traceback": tb,
                "note": "; ".join(problems) or (first[0][:110] if first else "")}
    return probe


def probes() -> list[tuple[str, object]]:
    return [
        ("malformed registry YAML", case(["run", "task=broken"], ("broken.yaml",),
                                         prepare=_write("data_registry/broken.yaml", "name: broken\nrecordings: [\n"))),
        ("unknown task", case(["run", "task=nope"], ("nope", "demo"), max_lines=3)),
        ("unknown target stage", case(["run", "nostage"], ("nostage",))),
        ("unknown parameter", case(["run", "smooth.windw=3"], ("windw",))),
        ("parameter of the wrong type", case(["run", "smooth.window=abc"], ("smooth.window", "abc"))),
        ("override without '='", case(["run", "smooth.window"], ("smooth.window",))),
        ("empty cache.dir", case(["run", "cache.dir="], ("cache.dir",))),
        ("cache.dir is a file", case(["run", "cache.dir={root}/pipeline.yaml"], ("pipeline.yaml",))),
        ("cache.dir is someone's folder", case(["gc", "--grace", "0", "cache.dir={root}/photos"], ("photos",),
                                               prepare=_write("photos/objects/2024/album/a.jpg", "jpeg"))),
        ("--items matching nothing", case(["run", "smooth", "--items", "zzz*"], ("zzz*",))),
        ("bad --grace", case(["gc", "--grace", "soon"], ("soon",))),
        ("-j not a number", case(["run", "-j", "abc"], ("abc",))),
        ("unknown executor", case(["run", "executor.name=ray"], ("ray",))),
        ("exclude names no recording", case(["run", "exclude=[nope]"], ("nope",))),
        ("a recording's file is missing", case(["run"], ("rec-1",),
                                               prepare=_replace("data_registry/demo.yaml", "raw/rec-1.npy",
                                                                "raw/gone.npy"))),
        ("a stage fails on one recording", case(["run", "smooth.fail_items=[rec-2]"], ("rec-2",))),
        ("show an item that does not exist", case(["show", "lift", "nope-item"], ("nope-item",))),
        ("unknown cache verb", case(["cache", "fly"], ("fly",))),
        # a fresh cache.dir: a run with nothing to compute never contacts the remote
        ("remote that refuses connections", case(["run", "cache.remote=ftp://127.0.0.1:{free}/x", "cache.dir={root}/c2",
                                                  "cache.remote_timeout_s=3"], ("ftp://127.0.0.1",),
                                                 rc="any", max_s=15)),
        ("remote that never answers", case(["run", "cache.remote=ftp://127.0.0.1:{hole}/x", "cache.dir={root}/c2",
                                            "cache.remote_timeout_s=3"], ("ftp://127.0.0.1",), rc="any", max_s=15)),
        ("credentials in a remote URL", case(["run", "cache.remote=s3://AKIAKEY:S3CRETPW@bucket/x",
                                              "cache.dir={root}/c2", "cache.remote_timeout_s=3"],
                                             ("s3://***@bucket/x",), rc="any", secret="S3CRETPW", max_s=30)),
        ("show --json into a closed pipe", case([], (), rc="any", shell="aina show pool demo --json | true")),
    ]
