"""The Ray executor against a real Ray cluster on loopback: a head node and a second node, one
CPU each, started by ``ray start`` for this module and stopped at its end.

The same items through the local pool and through Ray give the same values and, for a stage
(render with the mock renderer), byte-identical datasets; a worker killed mid-sample is retried
(or, without retries, recorded as failed) with nothing lost or half written; timeouts, raised
errors and crashes come back classified."""

from __future__ import annotations

import json
import os
import secrets
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import pytest

from gcdts.dataset.executor import WorkerPool, WorkItem, child_pythonpath
from gcdts.dataset.locks import process_alive

# Token authentication with a token of our own (not ~/.ray's) for the test cluster's nodes and
# for this process, which reads it when ray is first imported.
_AUTH = {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": secrets.token_hex(32)}
_SAVED_AUTH = {k: os.environ.get(k) for k in _AUTH}
os.environ.update(_AUTH)
ray = pytest.importorskip("ray", reason="Ray is not installed (pip install 'gcdts[ray]')")

from gcdts.dataset.pools import make_pool                # noqa: E402
from gcdts.dataset.ray_pool import ExecutorError, RayPool  # noqa: E402

pytestmark = pytest.mark.ray
TARGET = "gcdts.testing.pool_targets:work"
HOLD_ID = "rand_2CU0AIB2VI"
RENDERED = ("rand_0AAY3NQH8J", HOLD_ID, "rand_ZQFHURJ27G")      # three of the five GCD samples


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _our_processes(marker: str) -> list[int]:
    """Pids of live processes whose command line mentions ``marker`` (our cluster's folder)."""
    pids = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if marker in cmd:
            pids.append(int(d.name))
    return pids


@pytest.fixture(scope="module", autouse=True)
def _restore_auth_env():
    yield
    for k, v in _SAVED_AUTH.items():
        if v is None:
            os.environ.pop(k, None)
        else:
            os.environ[k] = v


@pytest.fixture(scope="module")
def cluster():
    """``(address, hold_dir)`` of a two-node Ray cluster; this process is connected to it."""
    base = Path(tempfile.mkdtemp(prefix="gcray", dir="/tmp"))   # short: unix socket paths
    port = _free_port()
    ray_cli = str(Path(sys.executable).parent / "ray")
    os.environ.update(_AUTH)
    env = dict(os.environ, PYTHONPATH=child_pythonpath(),
               RAY_USAGE_STATS_ENABLED="0", GCDTS_TEST_HOLD=f"{HOLD_ID}:{base / 'hold'}")
    # Ray replaces a loopback --node-ip-address by this machine's own address: the nodes
    # listen there (this machine only; nothing is fetched from anywhere).
    common = ["--block", "--num-cpus", "1", "--disable-usage-stats"]
    # The nodes run elsewhere than this process (cwd=base): tasks must work in our folder.
    procs = []
    logs = open(base / "ray-start.log", "ab")
    try:
        procs.append(subprocess.Popen(
            [ray_cli, "start", "--head", "--port", str(port), "--temp-dir", str(base / "t"),
             "--include-dashboard=false", *common], env=env, stdout=logs, stderr=logs, cwd=base,
            start_new_session=True))
        address = f"127.0.0.1:{port}"          # the GCS listens on every interface
        deadline = time.monotonic() + 120
        while True:
            try:
                socket.create_connection(("127.0.0.1", port), timeout=1).close()
                break
            except OSError:
                if time.monotonic() > deadline or procs[0].poll() is not None:
                    raise RuntimeError("Ray head did not start: "
                                       + (base / "ray-start.log").read_text()[-3000:])
                time.sleep(0.5)
        procs.append(subprocess.Popen([ray_cli, "start", "--address", address, *common],
                                      env=env, stdout=logs, stderr=logs, cwd=base,
                                      start_new_session=True))
        _connect(address)
        deadline = time.monotonic() + 120
        while sum(1 for n in ray.nodes() if n["Alive"]) < 2:
            if time.monotonic() > deadline:
                raise RuntimeError("the second Ray node did not join: "
                                   + (base / "ray-start.log").read_text()[-3000:])
            time.sleep(0.5)
        yield address, base / "hold"
    finally:
        if ray.is_initialized():
            ray.shutdown()
        for p in reversed(procs):                # `ray start --block` stops its node on SIGTERM
            if p.poll() is None:
                p.terminate()
        for p in reversed(procs):
            try:
                p.wait(timeout=60)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        deadline = time.monotonic() + 30
        while (left := _our_processes(str(base))) and time.monotonic() < deadline:
            time.sleep(0.5)
        for pid in left:                          # stragglers of our own cluster, by pid
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
        logs.close()
        if not left:
            shutil.rmtree(base, ignore_errors=True)
        assert not left, f"Ray processes of the test cluster outlived `ray stop`: {left}"


def _connect(address: str) -> None:
    if not ray.is_initialized():
        ray.init(address=address, log_to_driver=False, configure_logging=False)


def _by_id(results):
    out = {}
    for r in results:
        assert r.id not in out, f"{r.id} reported twice"
        out[r.id] = r
    return out


# ------------------------------------------------------------------------------- the factory

def test_factory_picks_the_pool_and_names_what_is_wrong(tmp_path):
    assert isinstance(make_pool("local", TARGET, workers=2), WorkerPool)
    pool = make_pool("ray", TARGET, workers=None, max_rss_mb=300, cpus_per_item=2)
    assert isinstance(pool, RayPool) and pool.cpus_per_item == 2 and pool.max_rss_mb == 300
    with pytest.raises(ExecutorError, match="unknown executor 'slurm'"):
        make_pool("slurm", TARGET)
    with pytest.raises(ExecutorError, match="needs --executor ray"):
        make_pool("local", TARGET, ray_address="127.0.0.1:6379")
    port = _free_port()                          # nothing listens there
    pool = make_pool("ray", TARGET, ray_address=f"127.0.0.1:{port}")
    with pytest.raises(ExecutorError, match=f"no Ray cluster reachable at 127.0.0.1:{port}"):
        list(pool.run([WorkItem("a", {})]))
    with pytest.raises(ExecutorError, match="expected HOST:PORT"):
        list(make_pool("ray", TARGET, ray_address="nonsense").run([WorkItem("a", {})]))


# ------------------------------------------------------------------------------------- values

def test_same_values_as_the_local_pool_and_resources_declared(cluster, tmp_path):
    _connect(cluster[0])
    items = [WorkItem(f"s{i}", {"x": i, "echo": ["é", {"k": i}], "sleep": 0.2}) for i in range(6)]
    items.append(WorkItem("cwd", {"do": "cwd"}))          # relative paths: the driver's folder
    local = _by_id(WorkerPool(TARGET, workers=2).run(items))
    pool = RayPool(TARGET, max_rss_mb=200, cpus_per_item=1, log_dir=tmp_path / "logs")
    remote = _by_id(pool.run(items))
    assert sorted(remote) == sorted(local) == sorted(i.id for i in items)
    for i in local:
        assert remote[i].ok and local[i].ok
        assert json.dumps(remote[i].value, sort_keys=True) == \
            json.dumps(local[i].value, sort_keys=True)
    assert remote["s3"].value["nested"]["t"] == [3, "3"]     # JSON round trip, as locally
    assert remote["cwd"].value["cwd"] == os.getcwd()
    # one CPU per item on two one-CPU nodes: both nodes' workers took items
    assert len({r.pid for r in remote.values()}) >= 2
    assert all(r.rss_mb and r.rss_mb > 1 for r in remote.values())
    # what the target printed is in the pool's log folder, one file per Ray worker process
    logs = {p.name: p.read_text() for p in (tmp_path / "logs").glob("ray-*.log")}
    assert {int(n.rsplit("-", 1)[1][:-4]) for n in logs} == {r.pid for r in remote.values()}
    text = "".join(logs.values())
    assert all(f"--- item s{i}\nwork x={i}\n" in text for i in range(6))
    # 3 CPUs per item: no node can take one; a startup limit fails them rather than hanging
    big = RayPool(TARGET, cpus_per_item=3, startup_timeout_s=3)
    res = _by_id(big.run(items[:1]))
    assert not res["s0"].ok and res["s0"].error["failure_class"] == "timeout"
    assert "did not start within 3 s" in res["s0"].error["message"]


# ------------------------------------------------------------------------------------ failures

def test_timeouts_errors_and_crashes_are_classified(cluster):
    _connect(cluster[0])
    items = [WorkItem("ok1", {"x": 1}), WorkItem("hang", {"do": "hang"}),
             WorkItem("raise", {"do": "raise", "id": "raise"}), WorkItem("ok2", {"x": 2}),
             WorkItem("segv", {"do": "segfault"}), WorkItem("ok3", {"x": 3})]
    pool = RayPool(TARGET, timeout_s=4, retries=1)
    t0 = time.monotonic()
    res = _by_id(pool.run(items))
    assert time.monotonic() - t0 < 60
    assert sorted(res) == sorted(i.id for i in items)
    assert sorted(i for i in res if res[i].ok) == ["ok1", "ok2", "ok3"]
    assert res["ok2"].value["x2"] == 4
    hang = res["hang"].error
    assert hang["failure_class"] == "timeout" and "no result after 4 s" in hang["message"]
    assert res["hang"].pid and not _alive_soon(res["hang"].pid)      # its worker was killed
    err = res["raise"].error
    assert err["failure_class"] == "error" and err["type"] == "SampleError"
    assert err["message"] == "broken input" and err["file"] == "/x/y.ply" and err["attempts"] == 1
    segv = res["segv"].error
    assert segv["failure_class"] == "signal" and segv["attempts"] == 2     # retried once
    assert "worker process died" in segv["message"] and "after 2 attempts" in segv["message"]


def _alive_soon(pid: int, wait_s: float = 10.0) -> bool:
    deadline = time.monotonic() + wait_s
    while process_alive(pid):
        if time.monotonic() > deadline:
            return True
        time.sleep(0.2)
    return False


def _kill_when_written(pid_file: Path, killed: list, timeout_s: float = 90.0,
                       check=None) -> threading.Thread:
    def run():
        deadline = time.monotonic() + timeout_s
        while not pid_file.exists():
            if time.monotonic() > deadline:
                return
            time.sleep(0.1)
        pid = int(pid_file.read_text())
        if check:
            check()
        os.kill(pid, signal.SIGKILL)
        killed.append(pid)
    t = threading.Thread(target=run, daemon=True)
    t.start()
    return t


@pytest.mark.parametrize("retries", [1, 0])
def test_a_worker_killed_mid_item_is_retried_or_recorded(cluster, tmp_path, retries):
    _connect(cluster[0])
    pid_file = tmp_path / "k.pid"
    items = [WorkItem(f"a{i}", {"x": i, "sleep": 0.3}) for i in range(3)]
    items.insert(1, WorkItem("k", {"do": "hold_once", "pid_file": str(pid_file), "x": 7}))
    killed: list[int] = []
    t = _kill_when_written(pid_file, killed)
    res = _by_id(RayPool(TARGET, retries=retries, timeout_s=100).run(items))
    t.join(5)
    assert len(killed) == 1
    assert sorted(res) == sorted(i.id for i in items)               # none lost, none twice
    assert all(res[i.id].ok for i in items if i.id != "k")
    if retries:
        assert res["k"].ok and res["k"].value["x2"] == 14 and res["k"].pid != killed[0]
    else:
        err = res["k"].error
        assert not res["k"].ok and err["failure_class"] == "signal"
        assert f"pid {killed[0]}" in err["message"]


# ------------------------------------------------------------------------- a stage end to end

def _render(monkeypatch, garments, out, **kw):
    from gcdts.render import batch
    from gcdts.render.config import RenderConfig
    monkeypatch.setattr(batch, "WORKER_TARGET", "gcdts.testing.pool_targets:fake_render_task")
    return batch.render_dataset([garments], out, RenderConfig(resolution=40), **kw)


def _tree_hashes(root: Path) -> dict:
    from gcdts.dataset.store import sha256_file
    return {p.relative_to(root).as_posix(): sha256_file(p)
            for p in sorted((root / "samples").rglob("*")) if p.is_file()}


def _done_lines(root: Path) -> list[dict]:
    lines = [json.loads(x) for x in (root / "manifest.jsonl").read_text().splitlines()]
    return [r for r in lines if r.get("stage") == "render"]


@pytest.fixture(scope="module")
def local_render(tmp_path_factory, gcd_sample_dirs):
    mp = pytest.MonkeyPatch()
    try:
        out = tmp_path_factory.mktemp("local") / "ds"
        summary = _render(mp, gcd_sample_dirs[0].parent, out, workers=2, only=RENDERED)
        assert summary.rendered == len(RENDERED) and not summary.failed
        return out
    finally:
        mp.undo()


def test_render_through_ray_is_byte_identical_and_survives_a_kill(cluster, local_render,
                                                                  gcd_sample_dirs, tmp_path,
                                                                  monkeypatch):
    address, hold = cluster
    ray.shutdown()               # the pool connects to the address itself, as the CLI's does
    out = tmp_path / "ds"
    hold.mkdir()                                 # the first attempt at HOLD_ID waits there
    killed: list[int] = []
    half = []

    def staged():                                # what is on disk while the sample is held
        half.extend(p for p in (out / ".staging").glob(f"{HOLD_ID}.*/views/front.png"))
        assert not (out / "samples" / HOLD_ID).exists()

    t = _kill_when_written(hold / f"{HOLD_ID}.pid", killed, check=staged)
    summary = _render(monkeypatch, gcd_sample_dirs[0].parent, out, executor="ray",
                      ray_address=address, only=RENDERED)
    t.join(5)
    assert not ray.is_initialized()              # the pool's own connection, closed after
    assert len(killed) == 1 and half, "the held sample was never killed mid-write"
    assert summary.rendered == len(RENDERED) and not summary.failed
    lines = _done_lines(out)
    assert sorted(r["id"] for r in lines) == sorted(RENDERED)                  # once each
    assert all(r["status"] == "done" for r in lines)
    # the same bytes as the local pool's run, the half-written front.png nowhere in samples/
    assert _tree_hashes(out) == _tree_hashes(local_render)
    local_files = {r["id"]: r["files"] for r in _done_lines(local_render)}
    assert {r["id"]: r["files"] for r in lines} == local_files
    assert json.loads((out / "splits.json").read_text()) == \
        json.loads((local_render / "splits.json").read_text())


def test_cli_render_executor_options(tmp_path, gcd_sample_dirs):
    """The CLI refuses --ray-address without --executor ray and names an unreachable address
    (before touching the dataset)."""
    from click.testing import CliRunner

    from gcdts.cli.render import render_cmd
    garments = str(gcd_sample_dirs[0].parent)
    r = CliRunner().invoke(render_cmd, ["--garments", garments, "--out", str(tmp_path / "a"),
                                        "--ray-address", "127.0.0.1:1"])
    assert r.exit_code == 2 and "--ray-address needs --executor ray" in r.output
    port = _free_port()
    r = CliRunner().invoke(render_cmd, ["--garments", garments, "--out", str(tmp_path / "b"),
                                        "--executor", "ray", "--ray-address", f"127.0.0.1:{port}"])
    assert r.exit_code == 1 and f"no Ray cluster reachable at 127.0.0.1:{port}" in r.output
    assert not (tmp_path / "b").exists()


@pytest.mark.slow
def test_without_an_address_a_local_instance_is_started_and_stopped():
    """No --ray-address: the pool starts a Ray instance of its own and stops it after the run
    (in a fresh process, so this test's cluster connection plays no part)."""
    base = Path(tempfile.mkdtemp(prefix="gclocal", dir="/tmp"))
    code = ("import json; from gcdts.dataset.ray_pool import RayPool; "
            "from gcdts.dataset.executor import WorkItem; "
            f"r = list(RayPool({TARGET!r}, timeout_s=60).run("
            "[WorkItem('a', {'x': 2}), WorkItem('b', {'do': 'raise'})])); "
            "print(json.dumps({x.id: [x.ok, x.value and x.value['x2'], "
            "(x.error or {}).get('failure_class')] for x in r}))")
    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_AUTH")}
    env.update(RAY_TMPDIR=str(base), PYTHONPATH=child_pythonpath())
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    assert json.loads(out.stdout.strip().splitlines()[-1]) == {"a": [True, 4, None],
                                                               "b": [False, None, "error"]}
    deadline = time.monotonic() + 30
    while (left := _our_processes(str(base))) and time.monotonic() < deadline:
        time.sleep(0.5)
    for pid in left:
        os.kill(pid, signal.SIGKILL)
    if not left:
        shutil.rmtree(base, ignore_errors=True)
    assert not left, f"the local Ray instance outlived the run: {left}"


@pytest.mark.blender
@pytest.mark.slow
def test_cycles_render_through_ray_equals_the_local_one(cluster, gcd_sample_dirs, tmp_path):
    """``gcdts render --executor ray --ray-address`` with Cycles: the same bytes as locally."""
    address, _ = cluster
    sid = gcd_sample_dirs[0].name
    common = ["--garments", str(gcd_sample_dirs[0].parent), "--resolution", "32", "--threads", "1",
              "--only", sid]
    env = dict(os.environ, PYTHONPATH=child_pythonpath())
    for name, extra in (("local", []), ("ray", ["--executor", "ray", "--ray-address", address])):
        r = subprocess.run([sys.executable, "-m", "gcdts", "render", *common,
                            "--out", str(tmp_path / name), *extra], env=env, capture_output=True,
                           text=True, timeout=600)
        assert r.returncode == 0, r.stderr[-3000:]
    assert _tree_hashes(tmp_path / "ray") == _tree_hashes(tmp_path / "local")
    assert len(_tree_hashes(tmp_path / "ray")) >= 17
    assert [ln["files"] for ln in _done_lines(tmp_path / "ray")] == \
        [ln["files"] for ln in _done_lines(tmp_path / "local")]


def test_annotate_and_qa_through_ray_match_the_local_executor(cluster, gcd_sample_dirs, tmp_path):
    """Every stage's pool comes from make_pool: `gcdts annotate` and `gcdts qa` with
    `--executor ray --ray-address` write the same annotation bytes and the same QA counts as the
    local worker pool (mock-rendered GCD samples)."""
    from click.testing import CliRunner

    from gcdts.cli import main
    from gcdts.testing.fake_render import fake_rendered_dataset
    address, _ = cluster
    ray.shutdown()               # the pools connect to the address themselves, as the CLI does
    roots = {}
    for kind in ("local", "ray"):
        root = tmp_path / kind
        fake_rendered_dataset(gcd_sample_dirs[1:3], root, size=64)
        extra = ["--executor", "ray", "--ray-address", address] if kind == "ray" else []
        r = CliRunner().invoke(main, ["annotate", str(root), "--workers", "2", *extra],
                               catch_exceptions=False)
        assert r.exit_code == 0, r.output
        r = CliRunner().invoke(main, ["qa", str(root), "--workers", "2", *extra],
                               catch_exceptions=False)
        assert r.exit_code in (0, 1), r.output
        roots[kind] = root
    def ann(root):
        return {p.relative_to(root).as_posix(): p.read_bytes()
                for p in sorted((root / "samples").rglob("annotation.*"))}
    a, b = ann(roots["local"]), ann(roots["ray"])
    assert len(a) == 4 and a == b
    qa = [json.loads((roots[k] / "qa" / "qa.json").read_text()) for k in ("local", "ray")]
    assert qa[0]["counts"] == qa[1]["counts"] and qa[0]["counts"]["samples_checked"] == 2
    assert qa[0]["flags"] == qa[1]["flags"]
    r = CliRunner().invoke(main, ["annotate", str(roots["local"]), "--ray-address", address])
    assert r.exit_code != 0 and "--ray-address needs --executor ray" in r.output
