"""The remote tier against a real S3 API on loopback (moto's server, s3fs, dummy credentials)."""
import json
import socket
import subprocess
import sys
import time

import boto3
import pytest
from moto.server import ThreadedMotoServer

BUCKET = "lab-bucket"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture
def s3(monkeypatch):
    port = _free_port()
    server = ThreadedMotoServer(ip_address="127.0.0.1", port=port, verbose=False)
    server.start()
    endpoint = f"http://127.0.0.1:{port}"
    creds = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing", "AWS_DEFAULT_REGION": "us-east-1"}
    for k, v in creds.items():
        monkeypatch.setenv(k, v)
    import urllib.request

    urllib.request.urlopen(urllib.request.Request(f"{endpoint}/moto-api/reset", method="POST"), timeout=10)
    client = boto3.client("s3", endpoint_url=endpoint, region_name="us-east-1")
    client.create_bucket(Bucket=BUCKET)
    yield {"server": server, "endpoint": endpoint, "client": client, "env": creds}
    server.stop()


def _machine(toy, s3, name, prefix="aina"):
    """Overrides that make `toy` act as machine `name`: its own local cache, the shared bucket."""
    toy.env.update(s3["env"])
    return [f"cache.dir={toy.root / ('cache-' + name)}", f"cache.remote=s3://{BUCKET}/{prefix}",
            f"+cache.remote_options.endpoint_url={s3['endpoint']}", "cache.remote_timeout_s=5"]


def _objects(s3, prefix="aina/objects/"):
    out = []
    for page in s3["client"].get_paginator("list_objects_v2").paginate(Bucket=BUCKET, Prefix=prefix):
        out += [o["Key"] for o in page.get("Contents", [])]
    return out


def test_machine_b_computes_nothing_machine_a_computed(toy, s3):
    a = toy.run_json(*_machine(toy, s3, "a"))
    assert len(toy.executed(a)) == 13
    assert sum(k.endswith("manifest.json") for k in _objects(s3)) == 13
    b = toy.run_json(*_machine(toy, s3, "b"))
    assert toy.executed(b) == set()
    assert {o["status"] for o in b["outcomes"]} == {"fetched"} and b["fetched_bytes"] > 0
    assert toy.aina("verify", *_machine(toy, s3, "b")).returncode == 0
    for m in (toy.root / "cache-a" / "objects").glob("*/*/*"):
        other = toy.root / "cache-b" / "objects" / m.relative_to(toy.root / "cache-a" / "objects")
        assert json.loads((m / "manifest.json").read_text())["files"] == json.loads((other / "manifest.json").read_text())["files"]
    status = json.loads(toy.aina("status", "--json", *_machine(toy, s3, "c")).stdout)
    assert {e["state"] for e in status["entries"]} == {"remote"}


def test_only_what_is_needed_is_fetched(toy, s3):
    toy.run_json(*_machine(toy, s3, "a"))
    b = toy.run_json("pool", *_machine(toy, s3, "b"))  # pool is remote: its upstream is not needed
    assert [(o["stage"], o["status"]) for o in b["outcomes"]] == [("pool", "fetched")]
    c = toy.run_json("pool", "lift.offset=0.75", *_machine(toy, s3, "c"))  # lift recomputes from fetched smooth
    statuses = {(o["stage"], o["item"]): o["status"] for o in c["outcomes"]}
    assert statuses[("smooth", "rec-0")] == "fetched" and statuses[("lift", "rec-0")] == "done"
    assert ("ingest", "rec-0") not in statuses


def test_a_corrupted_remote_chunk_is_detected_recomputed_and_repaired(toy, s3):
    toy.run_json(*_machine(toy, s3, "a"))
    ref = json.loads((toy.root / "cache-a/refs/demo/smooth/rec-0.json").read_text())
    chunk = next(k for k in _objects(s3) if f"/{ref['key']}/points/c/" in k)
    body = bytearray(s3["client"].get_object(Bucket=BUCKET, Key=chunk)["Body"].read())
    body[len(body) // 2] ^= 0xFF
    s3["client"].put_object(Bucket=BUCKET, Key=chunk, Body=bytes(body))
    b = toy.run_json(*_machine(toy, s3, "b"))
    assert any("smooth" in c and "checksum" in c for c in b["corrupt"])
    assert ("smooth", "rec-0") in toy.executed(b)
    assert toy.aina("verify", *_machine(toy, s3, "b")).returncode == 0
    c = toy.run_json(*_machine(toy, s3, "c"))  # the re-uploaded entry is good
    assert toy.executed(c) == set() and not c["corrupt"]


def test_an_unreachable_remote_gives_one_warning_and_correct_local_results(toy, s3):
    overrides = _machine(toy, s3, "a")
    overrides[2] = f"+cache.remote_options.endpoint_url=http://127.0.0.1:{_free_port()}"  # nothing listens
    t = time.time()
    run = toy.run_json(*overrides)
    assert time.time() - t < 60
    assert len(toy.executed(run)) == 13 and all(o["status"] == "done" for o in run["outcomes"])
    assert len(run["warnings"]) == 1 and "unavailable" in run["warnings"][0]
    assert toy.aina("verify", *overrides).returncode == 0


def test_remote_going_down_mid_run_leaves_local_results_correct(toy, s3):
    overrides = _machine(toy, s3, "a")
    cmd = [sys.executable, "-m", "aina_pipe.cli", "run", "--json", "smooth.sleep_s=0.1", *overrides]
    proc = subprocess.Popen(cmd, cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.time() + 60
    while time.time() < deadline and not any("/smooth/" in k for k in _objects(s3)):
        time.sleep(0.05)
    s3["server"].stop()
    out, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err
    run = json.loads(out)
    assert all(o["status"] == "done" for o in run["outcomes"]) and len(run["outcomes"]) == 13
    assert len(run["warnings"]) == 1 and "unavailable" in run["warnings"][0] or "failed" in run["warnings"][0]
    assert toy.aina("verify", "--keep", f"cache.dir={toy.root / 'cache-a'}").returncode == 0


def test_push_pull_and_remote_gc(toy, s3):
    local = [f"cache.dir={toy.root / 'cache-a'}"]
    toy.run_json(*local)  # computed without a remote
    assert _objects(s3) == []
    push = toy.aina("cache", "push", *_machine(toy, s3, "a")).stdout
    assert "uploaded 13 entries" in push
    assert "uploaded 0 entries" in toy.aina("cache", "push", *_machine(toy, s3, "a")).stdout
    # an interrupted upload: files but no manifest
    s3["client"].put_object(Bucket=BUCKET, Key="aina/objects/smooth/ab/" + "ab" * 32 + "/points/zarr.json", Body=b"{}")
    pull_b = _machine(toy, s3, "b")
    # machine b pulls what machine a's refs name: give b the same refs
    import shutil

    shutil.copytree(toy.root / "cache-a" / "refs", toy.root / "cache-b" / "refs")
    assert "downloaded 13 entries" in toy.aina("cache", "pull", *pull_b).stdout
    assert toy.executed(toy.run_json(*pull_b)) == set()
    gc = toy.aina("gc", "--grace", "0", *pull_b).stdout
    assert "remote entry without manifest" in gc and "ab" * 6 in gc
    assert not any("ab" * 32 in k for k in _objects(s3))
    assert sum(k.endswith("manifest.json") for k in _objects(s3)) == 13


def test_sigkill_during_upload_leaves_both_tiers_consistent(toy, s3):
    import os
    import signal

    overrides = _machine(toy, s3, "a")
    proc = subprocess.Popen([sys.executable, "-m", "aina_pipe.cli", "run", "-q", "smooth.sleep_s=0.05", *overrides],
                            cwd=toy.root, env=toy.env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            start_new_session=True)
    deadline = time.time() + 60
    while time.time() < deadline and not any("/smooth/" in k and "/c/" in k for k in _objects(s3)):
        time.sleep(0.01)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    assert toy.aina("verify", "--keep", *overrides).returncode == 0
    # machine b trusts only complete remote entries; whatever it misses it computes
    b = toy.run_json(*_machine(toy, s3, "b"))
    assert {o["status"] for o in b["outcomes"]} <= {"fetched", "done"} and not b["corrupt"]
    assert toy.aina("verify", *_machine(toy, s3, "b")).returncode == 0
    toy.aina("gc", "--grace", "0", *_machine(toy, s3, "b"))
    manifests = {k.rsplit("/", 2)[-2] for k in _objects(s3) if k.endswith("manifest.json")}
    folders = {k.split("/")[4] for k in _objects(s3)}
    assert folders == manifests  # no entry folder without its manifest is left


def test_credentials_in_the_url_reach_s3_and_are_never_printed_or_stored(toy, s3, tmp_path):
    overrides = _machine(toy, s3, "a")
    for k in s3["env"]:
        toy.env.pop(k)  # the URL's credentials are the only ones
    toy.env["AWS_DEFAULT_REGION"] = "us-east-1"
    overrides[1] = f"cache.remote=s3://AKIAURLKEY:url-s3cret@{BUCKET}/aina"
    proc = toy.aina("run", "--json", *overrides)
    assert json.loads(proc.stdout)["warnings"] == []
    assert sum(k.endswith("manifest.json") for k in _objects(s3)) == 13
    assert "s3://***@lab-bucket/aina" in toy.aina("status", *overrides).stdout
    for secret in ("AKIAURLKEY", "url-s3cret"):
        assert secret not in proc.stdout + proc.stderr
        assert [p for p in tmp_path.rglob("*") if p.is_file() and secret.encode() in p.read_bytes()] == []


def test_a_folder_remote_takes_a_push_and_gives_it_back(toy):
    """file:// and plain-path remotes (a shared drive): push makes the entry folders it writes into."""
    remote = f"cache.remote=file://{toy.root / 'shared-drive'}"
    toy.run_json(f"cache.dir={toy.root / 'cache-a'}")
    assert "uploaded 13 entries" in toy.aina("cache", "push", f"cache.dir={toy.root / 'cache-a'}", remote).stdout
    import shutil

    shutil.copytree(toy.root / "cache-a" / "refs", toy.root / "cache-b" / "refs")
    assert "downloaded 13 entries" in toy.aina("cache", "pull", f"cache.dir={toy.root / 'cache-b'}", remote).stdout
    assert toy.executed(toy.run_json(f"cache.dir={toy.root / 'cache-b'}", remote)) == set()
