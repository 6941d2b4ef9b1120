"""Open, close and read back Rerun recordings (written against rerun-sdk 0.41).

Writing
-------
``open_recording`` always creates an *explicit* ``rr.RecordingStream`` (never the
global one made by ``rr.init``), so several recordings can coexist in one
process.  Log with the stream's own methods::

    rec = open_recording("aina", mode="save", rrd_path=Path("out/run.rrd"))
    rec.set_time("frame", sequence=i)            # keyword-only: sequence= / duration= / timestamp=
    rec.log("world/points", rr.Points3D(xyz, colors=rgb))
    close_recording(rec)                         # flush + write the .rrd footer

Reading
-------
``read_rrd`` / ``read_rrd_column`` use rerun's own reader
(``rerun.chunk.RrdReader``; 0.41 has no ``rerun.dataframe`` module any more).
Entity paths are returned in rerun's canonical form with a leading ``/``
(``"/world/points"``); component names are rerun's ``"<Archetype>:<field>"``
identifiers (``"Points3D:positions"``).

``rerun`` is imported lazily inside every function: importing this module does
not import rerun.
"""

from __future__ import annotations

import os
import shlex
import shutil
import socket
import sys
import time
import urllib.parse
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

if TYPE_CHECKING:
    import pyarrow as pa
    import rerun as rr

__all__ = [
    "DEFAULT_GRPC_PORT",
    "DEFAULT_WEB_PORT",
    "MODES",
    "ViewerUnavailableError",
    "application_id",
    "close_recording",
    "how_to_open",
    "open_recording",
    "read_rrd",
    "read_rrd_column",
    "read_rrd_image",
    "read_rrd_rows",
    "rerun_executable",
    "web_viewer_url",
]

MODES = ("save", "spawn", "serve")

#: rerun's own defaults (``rr.serve_grpc`` / ``rr.spawn`` use 9876, ``rr.serve_web_viewer`` 9090).
DEFAULT_GRPC_PORT = 9876
DEFAULT_WEB_PORT = 9090

#: Recording properties (start time, name ...) live under this entity; hidden by ``read_rrd``.
_PROPERTIES_ENTITY = "/__properties"

#: Characters rerun keeps in an application id (an entry name); any other is replaced, with a warning.
_APP_ID_CHARS = frozenset("abcdefghijklmnopqrstuvwxyzABCDEFGHIJKLMNOPQRSTUVWXYZ0123456789_-")

# Seconds to wait for a spawned viewer to accept connections before giving up.
_SPAWN_CONNECT_TIMEOUT_S = 3.0


class ViewerUnavailableError(RuntimeError):
    """The native Rerun viewer cannot be started (no display, or executable missing)."""


# --------------------------------------------------------------------------------------
# Writing
# --------------------------------------------------------------------------------------


def application_id(*parts: str) -> str:
    """An application id rerun takes as it is: ``parts`` joined by ``-``, other characters as ``-``.

    Rerun turns an id with ``/``, ``.`` and the like into an entry name with a hash suffix and
    warns on every run; this one needs no such migration.
    """
    return "".join(c if c in _APP_ID_CHARS else "-" for c in "-".join(parts))


def web_viewer_url(web_port: int, grpc_url: str) -> str:
    """The web viewer's address that opens the recording served at ``grpc_url``, not the welcome screen."""
    return f"http://localhost:{web_port}/?url={urllib.parse.quote(grpc_url, safe='')}"


def rerun_executable() -> str | None:
    """Path of the ``rerun`` CLI/viewer console script installed by rerun-sdk, or None.

    Looks on ``PATH`` first, then next to the running interpreter (a venv's ``bin/``
    is often not on ``PATH`` when the venv is used without activating it).
    """
    found = shutil.which("rerun")
    if found:
        return found
    exe = "rerun.exe" if sys.platform.startswith("win") else "rerun"
    for cand in (Path(sys.executable).parent / exe, Path(sys.prefix) / "bin" / exe):
        if cand.is_file() and os.access(cand, os.X_OK):
            return str(cand)
    return None


def _has_display() -> bool:
    """Whether a native window can plausibly be opened."""
    if sys.platform == "darwin" or sys.platform.startswith("win"):
        return True
    return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))


def _port_open(host: str, port: int, timeout: float = 0.2) -> bool:
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def open_recording(
    application_id: str,
    *,
    mode: str,
    rrd_path: Path | None,
    recording_id: str | None = None,
    grpc_port: int | None = None,
    web_port: int | None = None,
) -> rr.RecordingStream:
    """Create an explicit ``rr.RecordingStream`` connected to one sink.

    Parameters
    ----------
    application_id:
        Rerun application id (recordings are grouped by it in the viewer).
    mode:
        ``"save"``  – stream to the ``.rrd`` file ``rrd_path`` (parent dirs are created).
        ``"spawn"`` – start the native viewer (``rerun`` executable) and stream to it over gRPC.
        Raises :class:`ViewerUnavailableError` immediately when there is no display
        (Linux without ``DISPLAY``/``WAYLAND_DISPLAY``/``WAYLAND_SOCKET``) or no ``rerun``
        executable, and also when the spawned viewer does not accept connections within a
        few seconds.  It never blocks indefinitely.
        ``"serve"`` – host a gRPC server (``rec.serve_grpc``, default port 9876) plus the web
        viewer over HTTP (``rr.serve_web_viewer``, default port 9090) and print the URL to
        open in a browser.  Keep the process alive while viewing.
    rrd_path:
        Required for ``"save"``; ignored by the other modes.
    recording_id:
        Optional recording id; defaults to a fresh random UUID (so two calls never merge).
    grpc_port, web_port:
        Override the ports used by ``"spawn"`` (grpc_port) and ``"serve"`` (both).
    """
    if mode not in MODES:
        raise ValueError(f"mode must be one of {MODES}, got {mode!r}")

    # Fail fast for "spawn" *before* importing rerun / creating anything.
    exe: str | None = None
    if mode == "spawn":
        if not _has_display():
            raise ViewerUnavailableError(
                "Cannot spawn the Rerun viewer: no display available "
                "(DISPLAY / WAYLAND_DISPLAY are not set). Use mode='save' and open the .rrd "
                "later with `rerun <file>.rrd`, or mode='serve' and open the printed URL in a browser."
            )
        exe = rerun_executable()
        if exe is None:
            raise ViewerUnavailableError(
                "Cannot spawn the Rerun viewer: the `rerun` executable (installed by rerun-sdk) "
                "was not found on PATH nor next to the Python interpreter."
            )
    if mode == "save" and rrd_path is None:
        raise ValueError("mode='save' requires rrd_path")

    import rerun as rr

    rec = rr.RecordingStream(
        application_id,
        recording_id=recording_id if recording_id is not None else str(uuid.uuid4()),
        make_default=False,
        make_thread_default=False,
    )

    if mode == "save":
        assert rrd_path is not None
        path = Path(rrd_path)
        path.parent.mkdir(parents=True, exist_ok=True)
        rec.save(path)
    elif mode == "spawn":
        port = grpc_port if grpc_port is not None else DEFAULT_GRPC_PORT
        # rr.spawn with the explicit executable path: it runs `rerun --port <port> ...`,
        # waits (up to a few s) for the port to open, then connects this stream to
        # rerun+http://127.0.0.1:<port>/proxy.  It only *warns* if the viewer died, so we check.
        rr.spawn(port=port, connect=False, executable_path=exe, recording=rec)
        deadline = time.monotonic() + _SPAWN_CONNECT_TIMEOUT_S
        while not _port_open("127.0.0.1", port):
            if time.monotonic() > deadline:
                rec.disconnect()
                raise ViewerUnavailableError(
                    f"The Rerun viewer ({exe}) was spawned but is not listening on port {port}; "
                    "it probably failed to open a window. Use mode='save' or mode='serve' instead."
                )
            time.sleep(0.1)
        rec.connect_grpc(f"rerun+http://127.0.0.1:{port}/proxy")
    else:  # serve
        gport = grpc_port if grpc_port is not None else DEFAULT_GRPC_PORT
        wport = web_port if web_port is not None else DEFAULT_WEB_PORT
        grpc_url = rec.serve_grpc(grpc_port=gport)  # e.g. "rerun+http://127.0.0.1:9876/proxy"
        rr.serve_web_viewer(web_port=wport, open_browser=False, connect_to=grpc_url)
        web_url = web_viewer_url(wport, grpc_url)
        print(f"[aina_pipe.viz] Rerun web viewer: {web_url}", flush=True)
        print(f"[aina_pipe.viz] Native viewer:    rerun --connect {grpc_url}", flush=True)
        rec._aina_web_url = web_url  # type: ignore[attr-defined]
        rec._aina_grpc_url = grpc_url  # type: ignore[attr-defined]

    return rec


def close_recording(rec: rr.RecordingStream, *, timeout_sec: float = 60.0) -> None:
    """Flush all pending data and close the sink(s).

    For a file sink, ``disconnect()`` finalises the file (writes the RRD footer /
    chunk manifest), so the ``.rrd`` is complete on disk when this returns.
    For "serve", this shuts the gRPC server down (late viewers will get nothing).
    Anything logged to ``rec`` afterwards is only buffered in memory.
    """
    try:
        rec.flush(timeout_sec=timeout_sec)
    finally:
        rec.disconnect()


def how_to_open(rrd_path: Path | str) -> str:
    """Shell commands to view a saved ``.rrd``.

    ``rerun`` is the console script installed by ``pip install rerun-sdk``
    (``rerun=rerun_cli.__main__:main``); ``python -m rerun`` is equivalent.
    """
    path = shlex.quote(str(Path(rrd_path).expanduser().resolve()))
    exe = rerun_executable()
    if exe is None or shutil.which("rerun") == exe:
        cmd = "rerun"
    else:  # e.g. venv not activated: give the full path so the command works as printed
        cmd = shlex.quote(exe)
    grpc_url = f"rerun+http://localhost:{DEFAULT_GRPC_PORT}/proxy"
    return (
        f"Native viewer:  {cmd} {path}\n"
        f"Web viewer:     {cmd} --web-viewer {path}\n"
        f"                (if no browser opens: {web_viewer_url(DEFAULT_WEB_PORT, grpc_url)})"
    )


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


def _norm_entity(entity_path: str) -> str:
    return "/" + entity_path.strip("/")


def _iter_chunks(rrd_path: Path | str, blueprint: bool = False) -> Iterator[Any]:
    """The chunks of the file's first recording, or (``blueprint``) of every blueprint it holds."""
    from rerun.chunk import RrdReader

    path = Path(rrd_path)
    if not path.is_file():
        raise FileNotFoundError(path)
    reader = RrdReader(path)
    if not blueprint:  # stream() with store=None -> the first *recording* store (blueprints are skipped).
        yield from reader.stream()
        return
    for store in reader.blueprints():
        yield from reader.stream(store=store)


def _field_meta(field: pa.Field) -> dict[str, str]:
    return {k.decode(): v.decode() for k, v in (field.metadata or {}).items()}


def read_rrd(rrd_path: Path | str, *, include_properties: bool = False, blueprint: bool = False) -> dict[str, set[str]]:
    """Per entity path, the set of component names logged there.

    Keys look like ``"/world/points"``; values like ``{"Points3D:positions", "Points3D:colors"}``.
    Timeline/index columns (``frame``, ``log_time``) and the row-id column are excluded.
    The recording-properties entity ``/__properties`` is hidden unless ``include_properties``.
    ``blueprint`` reads the blueprints sent with the recording instead (``/view/<id>/...``).
    """
    out: dict[str, set[str]] = {}
    for chunk in _iter_chunks(rrd_path, blueprint):
        entity = chunk.entity_path
        if entity.startswith(_PROPERTIES_ENTITY) and not include_properties:
            continue
        comps = out.setdefault(entity, set())
        for field in chunk.to_record_batch().schema:
            meta = _field_meta(field)
            if meta.get("rerun:kind") == "data":
                comps.add(meta.get("rerun:component", field.name))
    return out


def _arrow_to_numpy(arr: pa.Array) -> np.ndarray:
    """Convert one row's component batch (an Arrow array of instances) to numpy."""
    import pyarrow as pa

    t = arr.type
    if pa.types.is_fixed_size_list(t):
        child = _arrow_to_numpy(arr.flatten())
        return child.reshape((len(arr), t.list_size, *child.shape[1:]))
    if pa.types.is_list(t) or pa.types.is_large_list(t):
        items = [
            _arrow_to_numpy(arr[i].values) if arr[i].is_valid else np.empty(0) for i in range(len(arr))
        ]
        if items and all(x.shape == items[0].shape and x.dtype != object for x in items):
            return np.stack(items)
        obj = np.empty(len(items), dtype=object)
        obj[:] = items
        return obj
    if pa.types.is_struct(t) or pa.types.is_union(t) or pa.types.is_dictionary(t):
        obj = np.empty(len(arr), dtype=object)
        obj[:] = arr.to_pylist()
        return obj
    if pa.types.is_string(t) or pa.types.is_large_string(t):
        return np.array(arr.to_pylist(), dtype=object)
    return arr.to_numpy(zero_copy_only=False)


def _resolve_component(available: list[str], component: str) -> str | None:
    if component in available:
        return component
    short = [c for c in available if c.split(":")[-1] == component]
    return short[0] if len(short) == 1 else None


def read_rrd_rows(
    rrd_path: Path | str,
    entity_path: str,
    component: str,
    timeline: str | None = None,
    *,
    blueprint: bool = False,
) -> list[tuple[int | None, np.ndarray]]:
    """Like :func:`read_rrd_column` but each row is ``(time_on_timeline, data)``.

    ``time`` is the raw int64 index value (sequence number, or nanoseconds for
    duration/timestamp timelines); ``None`` for static rows or if ``timeline`` is None.
    Rows are in logging order (sorted by rerun's time-ordered RowId); ``blueprint`` reads the
    blueprints' entities instead of the recording's.
    """
    import pyarrow as pa

    entity = _norm_entity(entity_path)
    rows: list[tuple[bytes, int | None, np.ndarray]] = []
    seen_components: set[str] = set()
    found_entity = False
    for chunk in _iter_chunks(rrd_path, blueprint):
        if chunk.entity_path != entity:
            continue
        found_entity = True
        rb = chunk.to_record_batch()
        by_comp: dict[str, int] = {}
        row_id_idx = time_idx = None
        for i, field in enumerate(rb.schema):
            meta = _field_meta(field)
            kind = meta.get("rerun:kind")
            if kind == "data":
                by_comp[meta.get("rerun:component", field.name)] = i
            elif kind == "control":
                row_id_idx = i
            elif kind == "index" and timeline is not None and meta.get("rerun:index_name", field.name) == timeline:
                time_idx = i
        seen_components.update(by_comp)
        name = _resolve_component(list(by_comp), component)
        if name is None:
            continue
        col = rb.column(by_comp[name])
        row_ids = rb.column(row_id_idx) if row_id_idx is not None else None
        times = rb.column(time_idx) if time_idx is not None else None
        for r in range(rb.num_rows):
            if not col[r].is_valid:  # component not logged in this row
                continue
            values = col[r].values
            if not isinstance(values, pa.Array):
                values = pa.array(values)
            t = None
            if times is not None and times[r].is_valid:
                t = times.cast(pa.int64())[r].as_py()
            rid = row_ids[r].as_py() if row_ids is not None else b""
            rows.append((rid, t, _arrow_to_numpy(values)))
    if not found_entity:
        raise KeyError(f"entity {entity!r} not found in {rrd_path}")
    if _resolve_component(sorted(seen_components), component) is None:
        raise KeyError(f"component {component!r} not found on {entity!r}; have {sorted(seen_components)}")
    rows.sort(key=lambda x: x[0])
    return [(t, data) for _, t, data in rows]


def read_rrd_column(rrd_path: Path | str, entity_path: str, component: str, *,
                    blueprint: bool = False) -> list[np.ndarray]:
    """All values logged for ``component`` on ``entity_path``, one numpy array per log call.

    ``component`` is rerun's full name (``"Points3D:positions"``) or just the field
    (``"positions"``) if unambiguous on that entity.  Conversions:
    positions -> float32 ``(N, 3)``; colors -> uint32 ``(N,)`` packed ``0xRRGGBBAA``;
    scalars -> float64 ``(N,)``; image buffers -> uint8 ``(1, nbytes)`` (raw bytes, see
    :func:`read_rrd_image`); struct components (e.g. ``Image:format``) -> object array of dicts.
    Rows where the component is null are skipped.
    """
    return [data for _, data in read_rrd_rows(rrd_path, entity_path, component, blueprint=blueprint)]


# rerun.ChannelDatatype / rerun.ColorModel enum values (rerun/encodings/*.py, 0.41).
_CHANNEL_DTYPES = {
    6: np.uint8, 7: np.int8, 8: np.uint16, 9: np.int16, 10: np.uint32, 11: np.int32,
    12: np.uint64, 13: np.int64, 33: np.float16, 34: np.float32, 35: np.float64,
}  # fmt: skip
_COLOR_CHANNELS = {1: 1, 2: 3, 3: 4, 4: 3, 5: 4}  # L, RGB, RGBA, BGR, BGRA


def read_rrd_image(rrd_path: Path | str, entity_path: str) -> list[np.ndarray]:
    """Decode Image / DepthImage / SegmentationImage rows back to ``H x W [x C]`` arrays.

    Uses ``<Archetype>:buffer`` + ``<Archetype>:format`` on the entity.  Images logged
    with a ``pixel_format`` (YUV/NV12 ...) are not supported.
    """
    comps = read_rrd(rrd_path).get(_norm_entity(entity_path), set())
    archetypes = sorted({c.split(":")[0] for c in comps if c.endswith(":buffer")})
    if len(archetypes) != 1:
        raise KeyError(f"no unique image archetype on {entity_path!r}: {sorted(comps)}")
    arch = archetypes[0]
    buffers = read_rrd_column(rrd_path, entity_path, f"{arch}:buffer")
    formats = read_rrd_column(rrd_path, entity_path, f"{arch}:format")
    if len(formats) == 1 and len(buffers) > 1:  # format logged once (e.g. static)
        formats = formats * len(buffers)
    images = []
    for buf, fmt_arr in zip(buffers, formats, strict=True):
        fmt = fmt_arr[0]
        if fmt.get("pixel_format") is not None:
            raise NotImplementedError(f"pixel_format images are not supported: {fmt}")
        dtype = _CHANNEL_DTYPES[fmt["channel_datatype"] if fmt.get("channel_datatype") is not None else 6]
        h, w = fmt["height"], fmt["width"]
        raw = np.asarray(buf[0], dtype=np.uint8).tobytes()
        img = np.frombuffer(raw, dtype=dtype)
        cm = fmt.get("color_model")
        ch = _COLOR_CHANNELS[cm] if cm is not None else 1
        img = img.reshape((h, w, ch)) if cm is not None and ch > 1 else img.reshape((h, w))
        images.append(img)
    return images
