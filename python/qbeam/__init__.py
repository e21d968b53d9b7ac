"""qbeam: a Python way into a running qbeamd (docs/AGENTS.md).

* QbeamEnv: the loop as a Gymnasium environment, for an agent of one's own (needs numpy).
* Client: the REST API (docs/API.md), for experiment scripts (the standard library only).
"""

from .client import ApiError, Client
from .protocol import AgentError, Observation, Welcome

__all__ = ["AgentError", "ApiError", "Client", "Observation", "QbeamEnv", "Welcome"]
__version__ = "0.1.0"


def __getattr__(name):
    # QbeamEnv needs numpy; the REST client does not, so it is imported only when asked for.
    if name == "QbeamEnv":
        from .env import QbeamEnv

        return QbeamEnv
    raise AttributeError(f"module 'qbeam' has no attribute {name!r}")
