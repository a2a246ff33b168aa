"""The mixer's HTTP server: 4xx for bad requests, one log line each, and it keeps serving."""
import json
import os
import signal
import subprocess
import sys
from urllib.parse import urlsplit

import numpy as np
import pytest

from tests.helpers import request, sha


def test_page_space_and_frames(serve, plain_space_file):
    s = serve(plain_space_file)
    st, hd, body = request(s.url, "GET", "/")
    assert st == 200 and b"rendspaceMixer" in request(s.url, "GET", "/static/mixer.js")[2]
    assert b"<canvas" in body and hd["Content-Type"].startswith("text/html")
    st, _, body = request(s.url, "GET", "/api/space")
    info = json.loads(body)
    assert info["names"] == ["key", "fill", "rim", "lamp", "ambient"]
    assert [lv["width"] for lv in info["levels"]] == [192, 96, 48]
    st, hd, body = request(s.url, "POST", "/api/frame",
                           {"weights": {"key": 2}, "level": 1, "region": [10, 5, 40, 30]})
    assert st == 200 and len(body) == 40 * 30 * 4
    meta = json.loads(hd["X-Rendspace-Info"])
    assert meta["region"] == [10, 5, 40, 30] and "clipped" in meta
    st, _, body = request(s.url, "POST", "/api/frame",
                          {"weights": {}, "level": 2, "format": "f32"})
    assert st == 200 and np.frombuffer(body, np.float32).size == 48 * 36 * 3
    st, hd, body = request(s.url, "GET", "/api/basis?level=2&region=0,0,8,4")
    assert st == 200 and len(body) == 5 * 4 * 8 * 3 * 2
    st, _, body = request(s.url, "GET", "/api/thumbs")
    t = info["thumbnail"]
    assert st == 200 and len(body) == 5 * t["width"] * t["height"] * 4
    assert s.logs == []


@pytest.mark.parametrize("method,path,body,raw,headers,status,needle", [
    ("POST", "/api/frame", {"weights": {"spot": 1}}, None, None, 400, "unknown light"),
    ("POST", "/api/frame", None, b'{"weights": {"key": NaN}}', None, 400, "NaN"),
    ("POST", "/api/frame", None, b'{"weights": {"key": Infinity}}', None, 400, "Infinity"),
    ("POST", "/api/frame", {"weights": {"key": 1e300}}, None, None, 400, "float32"),
    ("POST", "/api/frame", None, b'{"weights": ', None, 400, "malformed JSON"),
    ("POST", "/api/frame", None, b"\xff\xfe", None, 400, "malformed JSON"),
    ("POST", "/api/frame", None, b"[1]", None, 400, "object"),
    ("POST", "/api/frame", {"weights": {}, "level": 99}, None, None, 400, "level"),
    ("POST", "/api/frame", None, b"{}", {"Content-Type": "text/plain"}, 415, "application/json"),
    ("POST", "/api/save", {"name": "../../evil.json", "look": {"weights": {}}}, None, None, 403,
     "outside"),
    ("POST", "/api/export", {"name": "/tmp/evil.exr", "look": {"weights": {}}}, None, None, 403,
     "outside"),
    ("POST", "/api/save", {"name": "x.json"}, None, None, 400, "look"),
    ("POST", "/api/daylight", {"direction": [0, 0, 1]}, None, None, 400, "neither"),
    ("POST", "/api/nothing", {}, None, None, 404, "no POST"),
    ("GET", "/api/frame", None, None, None, 405, "GET"),
    ("GET", "/etc/passwd", None, None, None, 404, "no page"),
    ("GET", "/static/../session.py", None, None, None, 404, "no page"),
    ("GET", "/api/basis?level=x", None, None, None, 400, "integers"),
    ("GET", "/api/space", None, None, {"Host": "evil.example:80"}, 403, "Host"),
    ("DELETE", "/api/space", None, None, None, 405, "DELETE"),
])
def test_bad_requests_get_4xx_change_nothing_and_are_logged(serve, plain_space_file, method,
                                                            path, body, raw, headers, status,
                                                            needle):
    s = serve(plain_space_file)
    out = s.session.folder
    before = sorted(os.listdir(out))
    st, hd, resp = request(s.url, method, path, body, raw=raw, headers=headers)
    assert st == status, resp
    msg = json.loads(resp)["error"]
    assert needle.lower() in msg.lower()
    assert sorted(os.listdir(out)) == before
    assert len(s.logs) == 1 and s.logs[0].startswith(f"mix: {status} {method}")
    assert "\n" not in s.logs[0]
    # still serving
    assert request(s.url, "POST", "/api/frame", {"weights": {}, "level": 2})[0] == 200


def test_oversized_body_and_second_export(serve, plain_space_file):
    s = serve(plain_space_file)
    st, _, _ = request(s.url, "POST", "/api/frame", raw=b"{}",
                       headers={"Content-Length": str(64 << 20)})
    assert st == 413
    look = {"weights": {"key": 0.5}}
    assert request(s.url, "POST", "/api/export", {"name": "e.exr", "look": look})[0] == 200
    first = sha(s.session.folder / "e.exr")
    st, _, body = request(s.url, "POST", "/api/export",
                          {"name": "e.exr", "look": {"weights": {"key": 3}}})
    assert st == 409 and "exists" in json.loads(body)["error"]
    assert sha(s.session.folder / "e.exr") == first
    assert any(ln.startswith("mix: 409 POST /api/export") for ln in s.logs)
    st, _, body = request(s.url, "POST", "/api/export",
                          {"name": "e.exr", "look": {"weights": {"key": 3}}, "overwrite": True})
    assert st == 200 and sha(s.session.folder / "e.exr") != first


@pytest.mark.slow
def _default_sigint():
    # a shell's background job ignores SIGINT, and a child inherits that; Python installs its
    # KeyboardInterrupt handler only where SIGINT is not ignored, so the server would never see
    # the Ctrl-C this test sends (it hung when the suite ran under `cmd &`)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def test_cli_serves_on_loopback_and_stops_on_ctrl_c(plain_space_file, tmp_path):
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    p = subprocess.Popen([sys.executable, "-m", "rendspace_photo.cli", "mix", str(plain_space_file),
                          "--no-browser", "--port", "0", "--json", "--dir", str(tmp_path)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env,
                         preexec_fn=_default_sigint)
    try:
        first = p.stdout.readline()
        url = json.loads(first)["url"]
        assert urlsplit(url).hostname == "127.0.0.1"
        st, _, _ = request(url, "GET", "/api/space")
        assert st == 200
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=180)   # generous: a loaded CI machine, not a time test
    finally:
        p.kill()
    assert p.returncode == 0, err
    assert "Traceback" not in err and "mix: stopped" in err


@pytest.mark.parametrize("argv,needle", [
    (["--port", "70000"], "--port"), (["--host", "not an address"], "--host"),
    (["--lat", "48"], "together"), (["--dir", "/nonexistent"], "--dir"),
    (["--look", "/nonexistent.json"], "does not exist"),
])
def test_cli_refuses_bad_arguments(cli, plain_space_file, argv, needle):
    from tests.helpers import assert_clean_error

    assert_clean_error(cli("mix", plain_space_file, "--no-browser", *argv), contains=needle)


def test_cli_refuses_a_non_rgb_space(cli, tmp_path):
    from rendspace_photo import RenderingSpace, save_space
    from tests.helpers import assert_clean_error

    sp = RenderingSpace(np.ones((2, 8, 8, 4), np.float32), ["a", "b"], colour_space="spectral",
                        bands=["b0", "b1", "b2", "b3"])
    save_space(sp, tmp_path / "s.exr")
    assert_clean_error(cli("mix", tmp_path / "s.exr", "--no-browser"), contains="RGB")


def test_concurrent_requests_are_served_consistently(serve, plain_space_file):
    """Eight clients at once (frames of different regions, daylight-free resolves, basis
    reads): every answer is 200 and equal to the same request made alone."""
    from concurrent.futures import ThreadPoolExecutor

    s = serve(plain_space_file)
    reqs = [("POST", "/api/frame", {"weights": {"key": 0.5 + i}, "level": i % 3,
                                    "format": "f32"}) for i in range(6)]
    reqs += [("POST", "/api/frame", {"weights": {}, "level": 0, "region": [i, i, 50, 40]})
             for i in range(6)]
    reqs += [("GET", "/api/basis?level=1&region=3,4,20,10", None)] * 4
    alone = [request(s.url, *r)[2] for r in reqs]
    with ThreadPoolExecutor(8) as pool:
        together = list(pool.map(lambda r: request(s.url, *r), reqs * 3))
    for i, (st, _, body) in enumerate(together):
        assert st == 200 and body == alone[i % len(reqs)]


def test_cli_port_in_use_is_a_clean_error(cli, plain_space_file, tmp_path):
    import socket

    from tests.helpers import assert_clean_error

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen(1)
        port = taken.getsockname()[1]
        res = cli("mix", plain_space_file, "--no-browser", "--port", port, "--dir", tmp_path)
    assert_clean_error(res, contains="cannot listen")
