"""qbeam: a Python way into a running qbeamd (docs/AGENTS.md).

* QbeamEnv: the loop as a Gymnasium environment, for an agent of one's own.
* Client: the REST API (docs/API.md), for experiment scripts.
"""

from .client import ApiError, Client
from .env import QbeamEnv
from .protocol import AgentError, Observation, Welcome

__all__ = ["AgentError", "ApiError", "Client", "Observation", "QbeamEnv", "Welcome"]
__version__ = "0.1.0"
