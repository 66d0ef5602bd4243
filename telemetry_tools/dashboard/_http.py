"""HTTP hardening of the dashboard's server (private).

The dashboard writes to the flight recording (test-point marks, alarm acknowledgements), so
a page of another site must not be able to drive it. A browser tricked by DNS rebinding
sends the attacker's host name in ``Host``; :class:`HostGuard` refuses every request whose
``Host`` is not this server (a loopback name, an IP literal, or a name the operator
allowed) with 403. Malformed requests (bad paths, bad JSON, unknown resources) get a 4xx
and one log line, never a traceback on the ground station's console.
"""

from __future__ import annotations

import ipaddress
import logging

__all__ = ["HostGuard", "install_error_handlers"]

_LOG = logging.getLogger("telemetry_tools.dashboard")


class HostGuard:
    """WSGI middleware: only requests addressed to this server pass.

    Parameters
    ----------
    app : WSGI application
    port : int
        The port served; a ``Host`` naming another port is refused.
    allowed_hosts : iterable of str
        Host names accepted besides ``localhost`` and IP literals (which DNS rebinding
        cannot use).
    """

    def __init__(self, app, port: int, allowed_hosts=()):
        self.app = app
        self.port = int(port)
        self.allowed = {"localhost", *(h.lower() for h in allowed_hosts)}
        self.refused = 0

    def host_ok(self, host: str | None) -> bool:
        if not host:
            return False
        name, port = host, None
        if host.startswith("["):  # [::1]:8050
            name, _, rest = host[1:].partition("]")
            port = rest[1:] if rest.startswith(":") else None
        elif host.count(":") == 1:
            name, port = host.split(":")
        if port is not None and port != str(self.port):
            return False
        name = name.lower().rstrip(".")
        if name in self.allowed:
            return True
        try:
            ipaddress.ip_address(name)
            return True
        except ValueError:
            return False

    def __call__(self, environ, start_response):
        host = environ.get("HTTP_HOST")
        if not self.host_ok(host):
            self.refused += 1
            _LOG.warning("dashboard: refused a request for Host %r (not this server)", host)
            body = b"403 Forbidden: this dashboard answers only requests addressed to it\n"
            start_response("403 Forbidden", [("Content-Type", "text/plain"),
                                             ("Content-Length", str(len(body)))])
            return [body]
        return self.app(environ, start_response)


def install_error_handlers(server) -> None:
    """Malformed requests on the Flask ``server`` answer 400 or 404 with one log line."""
    from dash import exceptions as dash_exc
    from werkzeug.exceptions import HTTPException

    not_found = tuple(getattr(dash_exc, n) for n in ("DependencyException",
                                                      "InvalidResourceError")
                      if hasattr(dash_exc, n))

    @server.errorhandler(Exception)
    def _error(exc):
        from flask import request

        if isinstance(exc, HTTPException):
            return exc
        if not_found and isinstance(exc, not_found):
            _LOG.warning("dashboard: 404 for %s (%s)", request.path, type(exc).__name__)
            return "404 Not Found\n", 404, {"Content-Type": "text/plain"}
        if isinstance(exc, (KeyError, TypeError, ValueError, IndexError)):
            # the request did not have the shape Dash expects
            _LOG.warning("dashboard: 400 for %s %s (%s: %s)", request.method, request.path,
                         type(exc).__name__, str(exc)[:200])
            _LOG.debug("dashboard: the 400's traceback", exc_info=exc)  # for a developer
            return "400 Bad Request\n", 400, {"Content-Type": "text/plain"}
        _LOG.error("dashboard: error on %s %s", request.method, request.path, exc_info=exc)
        return "500 Internal Server Error\n", 500, {"Content-Type": "text/plain"}
