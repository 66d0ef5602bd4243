"""The dashboard answers only requests addressed to it (issue 10 row 16: a POST with
``Host: attacker.example`` put a test-point mark into the flight recording and acknowledged
an alarm, a DNS-rebinding route), and malformed requests get a 4xx without a traceback."""

from __future__ import annotations

import http.client
import json
import logging
import socket

import numpy as np
import pytest

pytest.importorskip("dash")

from telemetry_tools import Block  # noqa: E402
from telemetry_tools.dashboard import build_app, serve_dashboard  # noqa: E402
from telemetry_tools.dashboard._http import HostGuard  # noqa: E402
from telemetry_tools.live_state import LiveState  # noqa: E402


def _port():
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _request(port, method, path, host, body=None):
    c = http.client.HTTPConnection("127.0.0.1", port, timeout=10)
    c.putrequest(method, path, skip_host=True)
    c.putheader("Host", host)
    if body is not None:
        data = json.dumps(body).encode() if not isinstance(body, bytes) else body
        c.putheader("Content-Type", "application/json")
        c.putheader("Content-Length", str(len(data)))
        c.endheaders(data)
    else:
        c.endheaders()
    r = c.getresponse()
    return r.status, r.read()


def _mark_request(label):
    return {"output": "mark.n_clicks", "outputs": {"id": "mark", "property": "n_clicks"},
            "inputs": [{"id": "mark", "property": "n_clicks", "value": 1}],
            "state": [{"id": "mark-label", "property": "value", "value": label}],
            "changedPropIds": ["mark.n_clicks"]}


def test_a_foreign_host_is_refused_and_cannot_mark_the_recording(caplog):
    state = LiveState()
    told = []
    state.on_operator = told.append  # what the monitor would record
    state.blocks([Block("fast", 0, 0, 100.0, ("hinge_moment_nm",), np.zeros((10, 1)))])
    port = _port()
    serve_dashboard(build_app(state), port=port)
    status, _ = _request(port, "POST", "/_dash-update-component", "attacker.example",
                         _mark_request("evil"))
    assert status == 403 and state.marks == [] and told == []
    status, _ = _request(port, "GET", "/", f"attacker.example:{port}")
    assert status == 403
    status, _ = _request(port, "GET", "/", f"127.0.0.1:{port + 1}")  # another port
    assert status == 403
    # the same request addressed to this server marks the test point (and records it)
    status, _ = _request(port, "POST", "/_dash-update-component", f"127.0.0.1:{port}",
                         _mark_request("TP 1"))
    assert status == 200 and [m.label for m in state.marks] == ["TP 1"]
    assert [e.kind.value for e in told] == ["test_point"]
    assert _request(port, "GET", "/", f"localhost:{port}")[0] == 200


def test_malformed_requests_get_a_4xx_without_a_traceback(caplog):
    port = _port()
    serve_dashboard(build_app(LiveState()), port=port)
    here = f"127.0.0.1:{port}"
    with caplog.at_level(logging.WARNING):
        assert _request(port, "GET", "/_dash-component-suites/dash/../../etc/passwd",
                        here)[0] == 404
        assert _request(port, "POST", "/_dash-update-component", here, b"{not json")[0] == 400
        assert _request(port, "POST", "/_dash-update-component", here,
                        {"output": "nothing.here"})[0] in (400, 404)
        assert _request(port, "GET", "/_dash-layout?x=%ff%fe", here)[0] == 200
    assert not any(r.exc_info for r in caplog.records)
    assert "Traceback" not in caplog.text


def test_host_names_the_guard_takes():
    g = HostGuard(None, 8050, ["groundstation.local"])
    ok = ["127.0.0.1:8050", "localhost:8050", "[::1]:8050", "10.1.2.3:8050",
          "groundstation.local:8050", "LOCALHOST:8050", "127.0.0.1"]
    bad = ["attacker.example", "attacker.example:8050", "127.0.0.1:80", "", None,
           "localhost.attacker.example:8050", "[::1]:9"]
    assert all(g.host_ok(h) for h in ok) and not any(g.host_ok(h) for h in bad)
