"""The viewer's server and export: the page, the data endpoints, traversal attempts, bad input."""

import base64
import csv
import gzip
import http.client
import json
import logging
import os
import shutil
import socket
import threading
import time

import numpy as np
import pytest

from tools.cli import main
from tools.config import config_from_dict
from tools.trial import run_trial
from tools.viewer.export import export_html
from tools.viewer.server import make_server, serving
from tools.viewer.source import ViewError, trial_info
from tools.viewer.trace import TRACE_DIR, chunk_name, read_trace

logging.getLogger("platforms.pybullet_sim").setLevel(logging.ERROR)
SECRET = "top-secret-beside-the-trial"


def small(**outputs):
    return config_from_dict(
        {
            "steps": 250,
            "pucks": {"count": 16, "colours": 2},
            "robots": {"count": 2},
            "outputs": {"every": 50, "progress": False, "snapshots": [0], **outputs},
        }
    )


@pytest.fixture(scope="module")
def trial(tmp_path_factory):
    """A finished trial with a trace every 5 steps, and a secret file beside it."""
    root = tmp_path_factory.mktemp("view")
    (root / "secret.txt").write_text(SECRET)
    run_trial(small(trace_every=5), root / "t")
    return root / "t"


@pytest.fixture(scope="module")
def server(trial):
    with serving(trial) as s:
        yield s


def get(server, path, *, method="GET", host=None):
    """One request sent exactly as written (no client-side normalisation of the path)."""
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=10)
    try:
        conn.putrequest(method, path, skip_host=True, skip_accept_encoding=True)
        conn.putheader("Host", host or f"127.0.0.1:{server.port}")
        conn.endheaders()
        r = conn.getresponse()
        return r.status, dict(r.getheaders()), r.read()
    finally:
        conn.close()


def decode(a):
    raw = gzip.decompress(base64.b64decode(a["gzip_b64"]))
    dtype = {"f4": "<f4", "i4": "<i4", "i1": "i1", "u2": "<u2"}[a["dtype"]]
    return np.frombuffer(raw, dtype).reshape(a["shape"])


def _csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


# --------------------------------------------------------------------------- the page and data


def test_page_and_its_assets(server):
    status, headers, body = get(server, "/")
    assert status == 200 and headers["Content-Type"].startswith("text/html")
    page = body.decode()
    assert '<script src="viewer.js"></script>' in page and 'href="viewer.css"' in page
    assert "default-src 'none'" in headers["Content-Security-Policy"]
    assert "http://" not in page and "https://" not in page  # nothing from elsewhere
    status, headers, js = get(server, "/viewer.js")
    assert status == 200 and headers["Content-Type"].startswith("text/javascript")
    assert b"window.cachecons" in js and b"http" not in js.replace(b"HTTP ", b"")
    status, headers, css = get(server, "/viewer.css")
    assert status == 200 and headers["Content-Type"].startswith("text/css")
    assert b"#arena" in css
    assert get(server, "/", method="HEAD")[2] == b""


def test_api_trial_says_what_the_files_say(server, trial):
    status, headers, body = get(server, "/api/trial")
    assert status == 200 and headers["Content-Type"] == "application/json"
    info = json.loads(body)
    summary = json.loads((trial / "summary.json").read_text())
    assert info["status"] == "finished"
    for k in ("stc", "twc", "final_pc", "steps_done"):
        assert info["summary"][k] == summary[k]
    metrics = _csv(trial / "metrics.csv")
    assert info["metrics"]["step"] == [int(r["step"]) for r in metrics]
    assert info["metrics"]["pc"] == [float(r["pc"]) for r in metrics]
    c = info["config"]
    assert (c["behaviour"], c["pucks"], c["robots"], c["seed"], c["steps"]) == (
        "cachecons",
        16,
        2,
        0,
        250,
    )
    assert c["colours"] == ["red", "green"]
    t = read_trace(trial)
    f = info["frames"]
    assert (f["source"], f["every"], f["count"], f["last_step"], f["stop"]) == (
        "trace",
        5,
        len(t),
        250,
        None,
    )
    sc = info["scene"]
    assert sc["n_pucks"] == 16 and sc["n_robots"] == 2 and sc["half_width_m"] == 0.935
    assert sc["robot_shape_m"]["hull"] and len(sc["colour_rgb"]) == 2
    assert "metrics.csv" in info["files"] and "snapshots/step_0000000.png" in info["files"]


def test_api_frames_are_the_trace(server, trial):
    t = read_trace(trial)
    _, _, body = get(server, "/api/frames?start=0")
    got = json.loads(body)
    a = got["arrays"]
    assert got["count"] == len(t) and got["state_names"] == list(t.state_names)
    np.testing.assert_array_equal(decode(a["steps"]), t.steps)
    np.testing.assert_array_equal(decode(a["puck_xy_m"]), t.puck_xy_m)
    np.testing.assert_array_equal(decode(a["robot_poses"]), t.robot_poses)
    np.testing.assert_array_equal(decode(a["state"]), t.state)
    np.testing.assert_array_equal(decode(a["carried"]), t.carried)
    np.testing.assert_array_equal(decode(a["cache_points_m"]), t.cache_points_m)
    _, _, body = get(server, "/api/frames?start=40")
    tail = json.loads(body)
    assert tail["start"] == 40 and tail["count"] == len(t) - 40
    np.testing.assert_array_equal(decode(tail["arrays"]["steps"]), t.steps[40:])
    assert get(server, "/api/frames?start=x")[0] == 400


def test_trial_files_are_served_read_only(server, trial):
    status, headers, body = get(server, "/files/metrics.csv")
    assert status == 200 and body == (trial / "metrics.csv").read_bytes()
    assert headers["Content-Type"].startswith("text/csv")
    status, headers, body = get(server, "/files/snapshots/step_0000000.png")
    assert status == 200 and body[:4] == b"\x89PNG"
    for method in ("POST", "PUT", "DELETE"):
        status, headers, _ = get(server, "/files/metrics.csv", method=method)
        assert status == 405 and headers["Allow"] == "GET, HEAD"
    assert (trial / "metrics.csv").is_file()


@pytest.mark.parametrize(
    "path",
    [
        "/files/../secret.txt",
        "/files/../../etc/passwd",
        "/files/%2e%2e/secret.txt",
        "/files/%2E%2E%2Fsecret.txt",
        "/files/%252e%252e/secret.txt",
        "/files/snapshots/../../secret.txt",
        "/files/./metrics.csv",
        "/files//etc/passwd",
        "/files/%2Fetc%2Fpasswd",
        "/files/..%5Csecret.txt",
        "/files/metrics.csv%00",
        "/files/",
        "/files/snapshots",
        "/files/link_out",
        "/files/dir_out/secret.txt",
        "/../secret.txt",
        "/%2e%2e/secret.txt",
        "/secret.txt",
        "/viewer.js/../../secret.txt",
        "/server.py",
        "/trace.py",
        "/viewer/viewer.js",
        "/etc/passwd",
    ],
)
def test_paths_outside_the_trial_get_404(server, trial, path):
    root = trial.parent
    if not (trial / "link_out").exists():
        os.symlink(root / "secret.txt", trial / "link_out")
        os.symlink(root, trial / "dir_out")
    status, _, body = get(server, path)
    assert status == 404, path
    assert SECRET.encode() not in body and b"root:" not in body


def test_a_symlink_inside_the_trial_is_served(server, trial):
    link = trial / "metrics_link.csv"
    if not link.exists():
        os.symlink(trial / "metrics.csv", link)
    status, _, body = get(server, "/files/metrics_link.csv")
    assert status == 200 and body == (trial / "metrics.csv").read_bytes()


def test_a_foreign_host_header_is_refused(server):
    assert get(server, "/api/trial", host="attacker.example:80")[0] == 421
    assert get(server, "/api/trial", host=f"localhost:{server.port}")[0] == 200


# --------------------------------------------------------------------------- bad input


def test_a_port_in_use_says_which_and_suggests_another(trial, capsys):
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        with pytest.raises(ViewError, match=rf"port {port} on 127.0.0.1 is in use.*--port"):
            make_server(trial, port=port)
        assert main(["view", str(trial), "--port", str(port), "--no-browser"]) == 2
    err = capsys.readouterr().err
    assert f"cachecons view: error: port {port} on 127.0.0.1 is in use" in err
    assert f"--port {port + 1}" in err


def test_not_a_trial_directory(tmp_path, capsys):
    assert main(["view", str(tmp_path / "nowhere"), "--no-browser"]) == 2
    assert "nowhere: no such directory" in capsys.readouterr().err
    assert main(["view", str(tmp_path), "--no-browser"]) == 2
    assert "not a trial directory (no config.yaml" in capsys.readouterr().err
    sweep = tmp_path / "sweep"
    (sweep / "trials" / "a" / "seed_000").mkdir(parents=True)
    (sweep / "sweep.yaml").write_text("format: x\n")
    with pytest.raises(ViewError, match=r"looks like a sweep: view one of its trials, e\.g\."):
        trial_info(sweep)
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "config.yaml").write_text("steps: 5\n")
    with pytest.raises(ViewError, match=r"config.yaml: not a trial's config"):
        trial_info(bad)
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ViewError, match="not a directory"):
        trial_info(f)
    assert main(["view", str(bad), "--port", "70000", "--no-browser"]) == 2


# --------------------------------------------------------------------------- no trace, cut trace


def test_a_trial_without_a_trace_views_at_the_metric_interval(trial, tmp_path):
    old = tmp_path / "old"
    shutil.copytree(trial, old, symlinks=True)
    shutil.rmtree(old / TRACE_DIR)
    with serving(old) as s:
        info = json.loads(get(s, "/api/trial")[2])
        frames = json.loads(get(s, "/api/frames")[2])
    f = info["frames"]
    assert (f["source"], f["every"], f["count"]) == ("csv", 50, 6)
    assert "no trace: replaying robots.csv and pucks.csv, every 50 steps" in info["notes"]
    assert info["scene"]["colour_rgb"] == [[0.9216, 0.0902, 0.0902], [0.0902, 0.9216, 0.0902]]
    np.testing.assert_array_equal(decode(frames["arrays"]["steps"]), [0, 50, 100, 150, 200, 250])
    pucks = _csv(old / "pucks.csv")
    xy = decode(frames["arrays"]["puck_xy_m"])
    assert xy[2, 3].tolist() == pytest.approx(
        [float(pucks[2 * 16 + 3]["x_m"]), float(pucks[2 * 16 + 3]["y_m"])]
    )
    colours = ["red", "green"]
    assert [colours[k] for k in info["scene"]["puck_colour"]] == [r["colour"] for r in pucks[:16]]
    robots = _csv(old / "robots.csv")
    names = frames["state_names"]
    st = decode(frames["arrays"]["state"])
    assert [names[k] for k in st.reshape(-1)] == [r["state"] for r in robots]
    carried = decode(frames["arrays"]["carried"])
    assert [int(c != -1) for c in carried.reshape(-1)] == [int(r["carrying"]) for r in robots]
    # what a robot carries: the colour of the puck in its pocket, as the trace recorded it
    t = read_trace(trial)
    perceived = t.carried[np.searchsorted(t.steps, [0, 50, 100, 150, 200, 250])]
    held = carried != -1
    assert held.any() and (carried[held] == perceived[held]).all()


def test_a_cut_trace_shows_what_is_complete_and_says_where_it_stops(trial, tmp_path):
    cut = tmp_path / "cut"
    shutil.copytree(trial, cut, symlinks=True)
    # 51 records, all in chunk 0: cut it in half
    chunk = cut / TRACE_DIR / chunk_name(0)
    chunk.write_bytes(chunk.read_bytes()[: len(chunk.read_bytes()) // 2])
    info = trial_info(cut)
    assert info["frames"]["count"] == 0
    assert info["frames"]["stop"] == (
        "trace/chunk_000000.npz is unreadable (truncated or half-written)"
    )


def test_a_running_trial_is_followed_as_its_files_grow_and_a_cut_trace_stops(tmp_path):
    out = tmp_path / "live"
    cfg = small(trace_every=2, flush_every_s=0.02, snapshots=[])
    done = threading.Event()
    errors = []

    def run():
        try:
            run_trial(cfg, out)
        except BaseException as e:  # pragma: no cover - reported below
            errors.append(e)
        finally:
            done.set()

    worker = threading.Thread(target=run, daemon=True)
    worker.start()
    deadline = time.monotonic() + 60
    while not (out / "config.yaml").is_file() and time.monotonic() < deadline:
        time.sleep(0.01)
    seen = []
    with serving(out) as s:
        while time.monotonic() < deadline:
            info = json.loads(get(s, "/api/trial")[2])
            seen.append((info["status"], info["frames"]["count"], len(info["metrics"]["step"])))
            if done.is_set() and info["status"] == "finished":
                break
            time.sleep(0.02)
        frames = json.loads(get(s, "/api/frames?start=0")[2])
    worker.join(10)
    assert not errors
    counts = [c for _, c, _ in seen]
    running = [c for st, c, _ in seen if st == "running"]
    assert running and any(0 < c < 126 for c in running), seen
    assert seen[-1][0] == "finished" and counts[-1] == 126 == frames["count"]
    assert seen[-1][2] == 6
    assert counts == sorted(counts)  # the trace only grows
    # cut in its second chunk (126 records: 100 and 26), it shows the first one
    chunk = out / TRACE_DIR / chunk_name(1)
    chunk.write_bytes(chunk.read_bytes()[:-100])
    info = trial_info(out)
    assert info["frames"]["count"] == 100 and info["frames"]["last_step"] == 198
    assert info["frames"]["stop"] == (
        "the trace stops at step 198: trace/chunk_000001.npz is unreadable "
        "(truncated or half-written)"
    )


# --------------------------------------------------------------------------- export


def test_export_holds_everything(trial, tmp_path, capsys):
    out = tmp_path / "view.html"
    assert main(["view", str(trial), "--export", str(out)]) == 0
    assert f"wrote {out}" in capsys.readouterr().out
    page = out.read_text()
    assert "http://" not in page and "https://" not in page
    assert "<script src=" not in page and '<link rel="stylesheet"' not in page
    start = page.index('<script id="trial-data" type="application/json">') + 48
    data = json.loads(page[start : page.index("</script>", start)])
    t = read_trace(trial)
    assert data["trial"]["frames"]["count"] == len(t) and data["trial"]["exported"]
    np.testing.assert_array_equal(decode(data["frames"]["arrays"]["puck_xy_m"]), t.puck_xy_m)
    with pytest.raises(ViewError, match="is a directory"):
        export_html(trial, tmp_path)
    with pytest.raises(ViewError, match="no such directory"):
        export_html(trial, tmp_path / "no" / "view.html")
