"""What the Python tests and benchmarks share to drive a real qbeamd over HTTP: a free port to
start it on, and one JSON call of its API.

    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "support"))
    from qbeam_http import call, free_port
"""

import json
import socket
import urllib.request


def free_port():
    """A TCP port on 127.0.0.1 that nothing listens on now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def call(base, method, path, body=None, timeout=10):
    """`method` `base``path` with `body` as JSON (when given); the answer's JSON, None when empty.
    A status of 400 or more raises urllib.error.HTTPError, whose body names the error."""
    data = None if body is None else json.dumps(body).encode()
    headers = {"Content-Type": "application/json"} if data is not None else {}
    req = urllib.request.Request(base + path, data=data, method=method, headers=headers)
    with urllib.request.urlopen(req, timeout=timeout) as res:
        return json.loads(res.read() or b"null")
