"""Client: qbeamd's REST API (docs/API.md) with nothing but the standard library."""

from __future__ import annotations

import json
import os
import urllib.error
import urllib.request


class ApiError(Exception):
    """A request the daemon refused (its code and message) or could not be reached."""


class Client:
    """``call(method, path, body)`` returns the response's JSON; mutating requests carry the
    bearer token (``token``, else $QBEAM_API_TOKEN)."""

    def __init__(self, url: str = "http://127.0.0.1:8080", token: str | None = None,
                 timeout_s: float = 30.0):
        self.url = url.rstrip("/")
        self.token = token if token is not None else os.environ.get("QBEAM_API_TOKEN", "")
        self.timeout_s = timeout_s

    def call(self, method: str, path: str, body=None):
        data = None if body is None else json.dumps(body).encode()
        request = urllib.request.Request(self.url + path, data=data, method=method)
        if data is not None:
            request.add_header("Content-Type", "application/json")
        if self.token and method != "GET":
            request.add_header("Authorization", "Bearer " + self.token)
        try:
            with urllib.request.urlopen(request, timeout=self.timeout_s) as response:
                return json.loads(response.read() or b"null")
        except urllib.error.HTTPError as e:
            try:
                error = json.loads(e.read())["error"]
                raise ApiError(f"{method} {path}: {e.code} {error['code']}: {error['message']}")
            except (ValueError, KeyError):
                raise ApiError(f"{method} {path}: HTTP {e.code}") from None
        except urllib.error.URLError as e:
            raise ApiError(f"{method} {path}: cannot reach {self.url} ({e.reason})") from None

    # The calls experiment scripts make most.
    def status(self):
        return self.call("GET", "/api/v1/status")

    def set_mode(self, mode: str, **fields):
        return self.call("PUT", "/api/v1/mode", {"mode": mode, **fields})

    def estop(self):
        return self.call("POST", "/api/v1/estop")

    def q(self):
        return self.call("GET", "/api/v1/q")

    def network(self):
        return self.call("GET", "/api/v1/network")

    def put_network(self, network):
        return self.call("PUT", "/api/v1/network", network)
