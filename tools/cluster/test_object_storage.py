"""Distributed conversion through object storage, against a real S3 server
(moto's, over HTTP on this machine): inputs read from a bucket, the plan,
the parts and the dataset written there, the dataset then read by URL; and
the rules that keep a bucket's other objects safe."""

import os
import re
import socket
import subprocess
import sys
import time
import urllib.request

import pytest

sys.path.insert(0, os.path.dirname(__file__))
import dask_convert  # noqa: E402
from test_dask_convert import POINTAO, SETTINGS, exported, scene  # noqa: E402,F401

BUCKET = "pointao-test"


def free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def s3(tmp_path_factory):
    """An S3 server on a free port, one bucket, and the variables object_store reads (set for every child)."""
    port = free_port()
    server = os.path.join(os.path.dirname(sys.executable), "moto_server")
    log = open(tmp_path_factory.mktemp("moto") / "moto.log", "w")
    proc = subprocess.Popen([server, "-H", "127.0.0.1", "-p", str(port)], stdout=log, stderr=subprocess.STDOUT)
    endpoint = f"http://127.0.0.1:{port}"
    for _ in range(200):
        try:
            with socket.create_connection(("127.0.0.1", port), timeout=0.1):
                break
        except OSError:
            time.sleep(0.05)
    http("PUT", f"{endpoint}/{BUCKET}", b"")
    saved = dict(os.environ)
    os.environ.update(
        AWS_ENDPOINT=endpoint,
        AWS_ALLOW_HTTP="true",
        AWS_ACCESS_KEY_ID="test",
        AWS_SECRET_ACCESS_KEY="test",
        AWS_REGION="us-east-1",
    )
    yield endpoint
    os.environ.clear()
    os.environ.update(saved)
    proc.terminate()
    proc.wait()


def http(method, url, data=None):
    """One request to the server (moto takes unsigned requests): the body."""
    # A body's type named: urllib's default (a form) has the server parse it as one.
    headers = {"Content-Type": "application/octet-stream"} if data is not None else {}
    with urllib.request.urlopen(urllib.request.Request(url, data=data, method=method, headers=headers)) as r:
        return r.read()


def keys(endpoint, prefix):
    body = http("GET", f"{endpoint}/{BUCKET}?list-type=2&prefix={prefix}").decode()
    return sorted(k[len(prefix) :] for k in re.findall(r"<Key>([^<]*)</Key>", body))


def run(*args):
    return subprocess.run([POINTAO, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.fixture(scope="module")
def tiles(scene, s3):
    """The scene as two tiles in the bucket (cut by `pointao export --bbox`), and their URLs' folder."""
    las, _ = scene
    d = os.path.dirname(las)
    single = os.path.join(d, "single")
    for i, box in enumerate(["549000,4179000,-10,550000,4181000,300", "550000,4179000,-10,551001,4181000,300"]):
        tile = os.path.join(d, f"tile-{i}.las")
        if not os.path.exists(tile):
            assert run("export", single, "--bbox", box, "-o", tile).returncode == 0
        with open(tile, "rb") as f:
            http("PUT", f"{s3}/{BUCKET}/tiles/tile-{i}.las", f.read())
    return f"s3://{BUCKET}/tiles/", [os.path.join(d, f"tile-{i}.las") for i in range(2)]


def test_inputs_parts_and_dataset_in_a_bucket_equal_a_local_conversion(tiles, s3, tmp_path):
    # The count pass split in two Dask tasks too, one tile each.
    url, local = tiles
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    reference = str(tmp_path / "local")
    assert run("convert", "-q", *local, "-o", reference, *SETTINGS).returncode == 0
    out, work = f"s3://{BUCKET}/e2e/ds", f"s3://{BUCKET}/e2e/work"
    args = [url, "-o", out, "--work", work, "--subsets", "3", "--count-tasks", "2", "--local-workers", "2"]
    args += ["--pointao", POINTAO]
    assert dask_convert.main(args + ["--threads", "1"] + SETTINGS) == 0
    # The dataset opens by its URL and holds the same points, byte for byte.
    assert exported(out, tmp_path / "a") == exported(reference, tmp_path / "b")
    assert keys(s3, "e2e/ds/") == ["hierarchy.bin", "metadata.json", "octree.bin"]
    # The merge removed the parts it merged; the plan and the two shares' counts stay (small objects).
    assert keys(s3, "e2e/work/") == ["counts-00000.json", "counts-00001.json", "plan.json"]


def test_a_retried_subset_keeps_its_part_and_an_unfinished_attempt_is_left_and_named(tiles, s3, tmp_path):
    url, _ = tiles
    plan = f"s3://{BUCKET}/retry/plan.json"
    assert run("plan", "-q", url, "-o", plan, "--subsets", "2", *SETTINGS).returncode == 0
    # A killed run's upload: files of an attempt, no manifest.
    http("PUT", f"{s3}/{BUCKET}/retry/part-0/attempt-elsewhere-1-1/octree.bin", b"half")
    part = f"s3://{BUCKET}/retry/part-0"
    done = run("convert", "--plan", plan, "--subset", "0", "-o", part)
    assert done.returncode == 0, done.stderr
    assert "left the files of attempt attempt-elsewhere-1-1" in done.stderr
    again = run("convert", "--json", "--plan", plan, "--subset", "0", "-o", part)
    assert '"kept": true' in again.stdout
    names = keys(s3, "retry/part-0/")
    assert len(names) == 5 and "attempt-elsewhere-1-1/octree.bin" in names, names
    # --clean-stale AGE removes an unfinished attempt that old.
    http("PUT", f"{s3}/{BUCKET}/retry/part-1/attempt-elsewhere-2-2/nodes.bin", b"half")
    time.sleep(1.5)
    part1 = f"s3://{BUCKET}/retry/part-1"
    cleaned = run("convert", "--plan", plan, "--subset", "1", "-o", part1, "--clean-stale", "1s")
    assert cleaned.returncode == 0 and "removed the unfinished attempt attempt-elsewhere-2-2" in cleaned.stderr
    names = keys(s3, "retry/part-1/")
    assert "part.json" in names and len(names) == 4, names
    # A merge given one part of two: one line naming the missing subset, nothing written.
    merge = run("merge", "--plan", plan, part, "-o", f"s3://{BUCKET}/retry/ds")
    assert merge.returncode != 0 and "subset 1 of 2: no part given" in merge.stderr
    assert len(merge.stderr.strip().splitlines()) == 1
    assert keys(s3, "retry/ds/") == []


def test_objects_that_are_not_ours_are_refused_and_left(tiles, s3):
    url, _ = tiles
    plan = f"s3://{BUCKET}/guard/plan.json"
    other = f"s3://{BUCKET}/guard/other.json"
    assert run("plan", "-q", url, "-o", plan, "--subsets", "2", *SETTINGS).returncode == 0
    assert run("plan", "-q", url, "-o", other, "--subsets", "3", *SETTINGS).returncode == 0
    # A plan exists: refused without --force.
    again = run("plan", "-q", url, "-o", plan, "--subsets", "2", *SETTINGS)
    assert again.returncode != 0 and "--force replaces it" in again.stderr
    # A part's place holding someone's file: refused, the file untouched.
    http("PUT", f"{s3}/{BUCKET}/guard/part-0/notes.txt", b"mine")
    refused = run("convert", "--plan", plan, "--subset", "0", "-o", f"s3://{BUCKET}/guard/part-0", "--force")
    assert refused.returncode != 0 and "notes.txt" in refused.stderr
    assert keys(s3, "guard/part-0/") == ["notes.txt"]
    # A part of another plan: refused, then replaced with --force (its attempt's files go with it).
    part = f"s3://{BUCKET}/guard/part-1"
    assert run("convert", "-q", "--plan", other, "--subset", "1", "-o", part).returncode == 0
    before = keys(s3, "guard/part-1/")
    refused = run("convert", "--plan", plan, "--subset", "1", "-o", part)
    assert refused.returncode != 0 and "another plan" in refused.stderr
    assert run("convert", "-q", "--plan", plan, "--subset", "1", "-o", part, "--force").returncode == 0
    after = keys(s3, "guard/part-1/")
    assert len(after) == 4 and not set(before) - {"part.json"} & set(after), (before, after)
    # A dataset's place holding someone's file: the merge refuses, writes nothing.
    http("PUT", f"{s3}/{BUCKET}/guard/ds/readme.md", b"mine")
    assert run("convert", "-q", "--plan", plan, "--subset", "0", "-o", f"s3://{BUCKET}/guard/p0").returncode == 0
    merge = run("merge", "--plan", plan, f"s3://{BUCKET}/guard/p0", part, "-o", f"s3://{BUCKET}/guard/ds", "--force")
    assert merge.returncode != 0 and "readme.md" in merge.stderr
    assert keys(s3, "guard/ds/") == ["readme.md"]
    # An http(s) server is read only.
    served = run("merge", "--plan", plan, f"s3://{BUCKET}/guard/p0", part, "-o", "http://127.0.0.1:9/ds")
    assert served.returncode != 0 and "read only" in served.stderr
