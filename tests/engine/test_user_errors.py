"""User mistakes give one clear message naming the file, parameter or URL — never a traceback —
and secrets are never printed or stored (issue #27, items 5 and 6)."""
import json
import socket
import subprocess
import sys
import time

import pytest

from aina_pipe import cli


@pytest.fixture
def aina(toy, monkeypatch, capsys):
    """`aina ARGS` in this process against the toy project: (exit code, stdout, stderr)."""
    for k, v in toy.env.items():
        monkeypatch.setenv(k, v)
    monkeypatch.chdir(toy.root)

    def run(*args: str) -> tuple[int, str, str]:
        try:
            rc = cli.main(list(args))
        except SystemExit as exc:
            rc = exc.code if isinstance(exc.code, int) else (print(exc.code, file=sys.stderr) or 1)
        out, err = capsys.readouterr()
        return rc, out, err
    return run


def _one_line_error(rc: int, out: str, err: str) -> str:
    assert rc != 0 and "Traceback" not in out + err
    lines = [line for line in err.splitlines() if line.strip()]
    assert len(lines) == 1, err
    return lines[0]


def _port(listen: bool = False) -> tuple[int, socket.socket | None]:
    """A loopback port that refuses (listen=False) or accepts and never answers (a blackhole)."""
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    if listen:
        s.listen(16)
        return port, s
    s.close()
    return port, None


def test_a_malformed_registry_yaml_names_the_file_and_line(toy, aina):
    (toy.root / "data_registry" / "demo.yaml").write_text("name: demo\nrecordings:\n  - {id: rec-0, role: wild\n  - x: [\n")
    line = _one_line_error(*aina("status"))
    assert "data_registry/demo.yaml, line 4" in line


def test_a_wrong_param_type_is_refused_before_anything_runs(toy):
    proc = toy.aina("run", "smooth.window=abc", check=False)
    assert proc.returncode == 2 and "Traceback" not in proc.stderr
    assert "smooth.window='abc': expected int" in proc.stderr
    assert not (toy.cache / "logs").exists()  # nothing ran


def test_unknown_params_and_overrides_without_equals_are_one_line(aina):
    assert "unknown parameter smooth.foo" in _one_line_error(*aina("status", "smooth.foo=1"))
    assert "smooth.window=VALUE" in _one_line_error(*aina("status", "smooth.window"))
    assert "smooth.window=VALUE" in _one_line_error(*aina("run", "smooth.window"))


def test_an_unknown_task_lists_the_tasks(aina):
    line = _one_line_error(*aina("status", "task=nope"))
    assert "unknown task 'nope'" in line and "demo" in line


def test_items_matching_nothing_fail_naming_the_pattern(aina):
    line = _one_line_error(*aina("run", "smooth", "--items", "zzz*"))
    assert "'zzz*'" in line and "rec-0" in line


def test_a_cache_dir_that_is_or_is_under_a_file_is_one_message(toy, aina):
    (toy.root / "not-a-folder").write_text("")
    assert "not-a-folder is not an aina cache" in _one_line_error(*aina("status", f"cache.dir={toy.root / 'not-a-folder'}"))
    line = _one_line_error(*aina("run", f"cache.dir={toy.root / 'not-a-folder' / 'sub'}"))
    assert line.startswith(f"aina run: cache.dir {toy.root / 'not-a-folder' / 'sub'}: Not a directory")


def test_a_closed_pipe_ends_quietly(toy):
    toy.aina("run", "smooth", "--items", "rec-0")
    proc = subprocess.Popen([sys.executable, "-m", "aina_pipe.cli", "show", "smooth", "rec-0", "--json"],
                            cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()  # the reader is gone before anything is written (like `| head` that has had enough)
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=60) in (0, 141) and "Traceback" not in err and err == ""


def test_a_disk_full_failure_is_said_once_instead_of_excluding_recordings(toy):
    toy.edit("toystages/smooth.py", '    pts = np.asarray(ingest["points"])',
             '    import errno, os\n    raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), "/tmp/full/x")')
    proc = toy.aina("run", check=False)
    assert proc.returncode == 1
    assert proc.stdout.count("disk full at /") == 1 and "exclude=" not in proc.stdout


@pytest.mark.parametrize("listen", [False, True], ids=["refused", "blackhole"])
def test_an_unreachable_remote_is_one_bounded_warning(toy, listen):
    port, sock = _port(listen)
    try:
        t = time.time()
        run = toy.run_json(f"cache.remote=ftp://127.0.0.1:{port}/x", "cache.remote_timeout_s=2")
        assert time.time() - t < 15
    finally:
        if sock is not None:
            sock.close()
    assert all(o["status"] == "done" for o in run["outcomes"]) and len(run["outcomes"]) == 13
    assert len(run["warnings"]) == 1 and f"ftp://127.0.0.1:{port}/x unavailable" in run["warnings"][0]


def test_a_no_op_run_does_not_wait_for_a_dead_remote(toy):
    toy.run_json()
    port, _ = _port()
    toy.env.update(AWS_ACCESS_KEY_ID="k", AWS_SECRET_ACCESS_KEY="s", AWS_DEFAULT_REGION="us-east-1")
    run = toy.run_json("cache.remote=s3://bucket/x", f"+cache.remote_options.endpoint_url=http://127.0.0.1:{port}")
    assert toy.executed(run) == set() and run["wall_seconds"] < 1.0 and run["warnings"] == []


def test_credentials_in_a_remote_url_are_never_printed_or_stored(toy, tmp_path):
    port, _ = _port()
    url = "s3://AKIASECRETKEY:pa55-w0rd@bucket/x"
    proc = toy.aina("run", "--json", f"cache.remote={url}", f"+cache.remote_options.endpoint_url=http://127.0.0.1:{port}",
                    "cache.remote_timeout_s=2", check=False)
    run = json.loads(proc.stdout)
    assert len(toy.executed(run)) == 13 and "s3://***@bucket/x" in run["warnings"][0]
    for secret in ("AKIASECRETKEY", "pa55-w0rd"):
        assert secret not in proc.stdout + proc.stderr
        leaks = [p for p in tmp_path.rglob("*") if p.is_file() and secret.encode() in p.read_bytes()]
        assert leaks == []


def test_an_unknown_cache_verb_is_named(aina):
    line = _one_line_error(*aina("cache", "fly"))
    assert "unknown verb 'fly'" in line and "push or pull" in line
