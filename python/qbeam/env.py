"""QbeamEnv: the daemon's loop as a Gymnasium environment (docs/AGENTS.md).

The daemon keeps the period, the angle limit, the end stops, the e-stop and the fallback; the
agent chooses the angle. Two clocks:

* ``"lockstep"``: the simulated plant advances one period per step(), as fast as the agent goes.
  step(a) writes a, advances one period and returns that period's reading.
* ``"realtime"``: the loop's own period (the rig, or the simulated plant at its sim speed). The
  action answering an observation is written at the next period, so the reading step() returns
  is the outcome of the angle before it: one period of transport delay. An agent that misses
  ``agent.deadline_misses`` periods in a row loses the ball to the fallback.
"""

from __future__ import annotations

import math
import os
import socket
from typing import Any

import numpy as np

from . import protocol
from .protocol import AgentError, Observation

try:  # Gymnasium when it is there; the same API without it.
    import gymnasium
    from gymnasium import spaces

    _Base: Any = gymnasium.Env
except ImportError:  # pragma: no cover - depends on the machine
    gymnasium = None
    spaces = None
    _Base = object


class Box:
    """The part of gymnasium.spaces.Box an agent uses, for machines without Gymnasium."""

    def __init__(self, low, high, dtype=np.float64, seed: int | None = None):
        self.low = np.asarray(low, dtype=dtype)
        self.high = np.asarray(high, dtype=dtype)
        self.shape = self.low.shape
        self.dtype = np.dtype(dtype)
        self._rng = np.random.default_rng(seed)

    def sample(self):
        return self._rng.uniform(self.low, self.high).astype(self.dtype)

    def contains(self, x) -> bool:
        x = np.asarray(x, dtype=self.dtype)
        return x.shape == self.shape and bool(np.all(x >= self.low) and np.all(x <= self.high))

    def seed(self, seed: int | None = None):
        self._rng = np.random.default_rng(seed)


def _box(low, high):
    if spaces is not None:
        return spaces.Box(np.asarray(low, dtype=np.float64), np.asarray(high, dtype=np.float64),
                          dtype=np.float64)
    return Box(low, high)


def default_socket() -> str:
    """$QBEAM_AGENT_SOCKET, else the daemon's default in ./state."""
    return os.environ.get("QBEAM_AGENT_SOCKET", os.path.join("state", "agent.sock"))


class QbeamEnv(_Base):
    """The ball and beam of a running qbeamd, one agent at a time.

    Observation: ``[position_m, velocity_m_s, angle_rad]`` (the reading, the loop's velocity
    estimate, the angle commanded in that period). Action: the beam angle in rad, within the
    daemon's learn.action_limit_deg. Reward: eq. 7 of the paper on the reading step() returns.
    terminated: the ball settled in the goal state (the paper's settle rule, unless
    ``settle_ends=False``) or reached an end stop (unless ``end_stops_end=False``: the paper's
    trials go on there); truncated: the episode's length, or the loop
    left mode agent (``info["end"]`` is then ``"fallback"`` or ``"left"``).
    """

    metadata = {"render_modes": []}

    def __init__(self, socket_path: str | None = None, *, clock: str = "lockstep",
                 token: str | None = None, settle_ends: bool = True, end_stops_end: bool = True,
                 max_iterations: int = 0, timeout_s: float = 5.0):
        if clock not in ("lockstep", "realtime"):
            raise ValueError(f"clock: {clock!r} is not 'lockstep' or 'realtime'")
        self.clock = clock
        self.socket_path = socket_path or default_socket()
        self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_SEQPACKET)
        self._timeout_s = timeout_s
        self._sock.settimeout(timeout_s)
        try:
            self._sock.connect(self.socket_path)
        except OSError as e:
            self._sock.close()
            raise AgentError(0, f"cannot connect to {self.socket_path}: {e.strerror}; is "
                                "qbeamd serve running with that state directory?") from e
        if token is None:
            token = os.environ.get("QBEAM_API_TOKEN", "")
        code = protocol.CLOCK_LOCK_STEP if clock == "lockstep" else protocol.CLOCK_REAL_TIME
        self._send(protocol.hello(code, settle_ends, end_stops_end, max_iterations, token))
        welcome = self._receive()
        if not isinstance(welcome, protocol.Welcome):
            raise AgentError(0, "the daemon did not welcome the agent")
        self.welcome = welcome
        limit = welcome.action_limit_rad
        self.action_space = _box([-limit], [limit])
        self.observation_space = _box([0.0, -math.inf, -math.pi / 2],
                                      [welcome.beam_length_m, math.inf, math.pi / 2])
        self._last: Observation | None = None
        self._closed = False

    # --- Gymnasium's API ---
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """A new episode: the ball at ``options["start_m"]`` or at random (learn.start_*); a seed
        restarts the daemon's starts and sensor noise from it."""
        if _Base is not object:
            super().reset(seed=seed)
        start_m = float((options or {}).get("start_m", -1.0))
        before = self._drain_newest() or self._last
        self._send(protocol.reset(0 if seed is None else int(seed), start_m))
        if self.clock == "lockstep":
            obs = self._receive_observation()
        else:
            episode = before.episode if before else 0
            obs = self._receive_observation()
            while obs.mode == "agent" and (obs.episode <= episode or obs.placing):
                obs = self._receive_observation()
        if obs.mode != "agent":
            raise AgentError(409, f"the loop left mode agent (now {obs.mode}, {obs.end})")
        self._last = obs
        return self._array(obs), self._info(obs)

    def step(self, action):
        if self._last is None:
            raise AgentError(409, "step() before reset()")
        angle = float(np.asarray(action, dtype=np.float64).reshape(-1)[0])
        self._send(protocol.act(self._last.period, angle))
        if self.clock == "lockstep":
            obs = self._receive_observation()
        else:
            obs = self._receive_observation()
            while obs.period <= self._last.period and obs.mode == "agent":
                obs = self._receive_observation()
            obs = self._drain_newest() or obs
        self._last = obs
        terminated = obs.end in ("settled", "end_stop")
        truncated = obs.end in ("max_iterations", "fallback", "left") or obs.mode != "agent"
        return self._array(obs), obs.reward, terminated, truncated, self._info(obs)

    def close(self):
        if not self._closed:
            self._closed = True
            try:
                self._sock.send(protocol.bye())
            except OSError:
                pass
            self._sock.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    @property
    def last_observation(self) -> Observation | None:
        return self._last

    # --- the socket ---
    def _send(self, frame: bytes):
        try:
            self._sock.send(frame)
        except OSError as e:
            # The daemon refused and hung up (another agent, a bad frame): its reason is queued.
            try:
                reply = self._sock.recv(512)
            except OSError:
                reply = b""
            if reply:
                protocol.decode(reply)
            raise AgentError(0, f"the daemon closed the agent socket ({e.strerror})") from e

    def _receive(self):
        try:
            frame = self._sock.recv(512)
        except socket.timeout as e:
            raise AgentError(504, "the daemon did not answer in time") from e
        except ConnectionResetError as e:
            raise AgentError(0, "the daemon reset the agent socket's connection") from e
        if not frame:
            raise AgentError(0, "the daemon closed the agent socket")
        return protocol.decode(frame)

    def _receive_observation(self) -> Observation:
        obs = self._receive()
        if not isinstance(obs, Observation):
            raise AgentError(0, "expected an observation")
        return obs

    def _drain_newest(self) -> Observation | None:
        """Real time: the newest observation already queued, or None (always in lock-step)."""
        newest = None
        if self.clock != "realtime":
            return None
        self._sock.setblocking(False)
        try:
            while True:
                try:
                    frame = self._sock.recv(512)
                except BlockingIOError:
                    break
                if not frame:
                    break
                obs = protocol.decode(frame)
                if isinstance(obs, Observation):
                    newest = obs
        finally:
            self._sock.settimeout(self._timeout_s)
        return newest

    @staticmethod
    def _array(obs: Observation) -> np.ndarray:
        return np.array([obs.position_m, obs.velocity_m_s, obs.angle_rad], dtype=np.float64)

    @staticmethod
    def _info(obs: Observation) -> dict:
        return {
            "period": obs.period, "episode": obs.episode, "time_s": obs.time_s,
            "iteration": obs.iteration, "end": obs.end, "mode": obs.mode, "fresh": obs.fresh,
            "actions": obs.actions, "late": obs.late, "misses": obs.misses,
            "misses_in_row": obs.misses_in_row,
        }
