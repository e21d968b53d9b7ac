"""The agent socket's frames (docs/AGENTS.md, "The socket").

The same table as daemon/src/serve/agent_protocol.hpp, in struct notation: one frame per
SOCK_SEQPACKET message, little-endian, no padding, each starting with the magic, its type and the
protocol's version.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

MAGIC = 0x31414251  # "QBA1"
VERSION = 1

HELLO, WELCOME, ERROR, RESET, ACT, OBSERVATION, BYE = 1, 2, 3, 4, 5, 6, 7

CLOCK_REAL_TIME = 0
CLOCK_LOCK_STEP = 1

HEADER = struct.Struct("<IHH")
HELLO_FRAME = struct.Struct("<IHHBBHi128s")
WELCOME_FRAME = struct.Struct("<IHHddddddddiiiBBH")
ERROR_FRAME = struct.Struct("<IHHHHI240s")
RESET_FRAME = struct.Struct("<IHHQd")
ACT_FRAME = struct.Struct("<IHHQd")
OBSERVATION_FRAME = struct.Struct("<IHHQQQdddddiiQQQBBBBI")
BYE_FRAME = struct.Struct("<IHH")

#: How an episode (or the agent's control) ended, by the code an observation carries.
ENDS = ("running", "settled", "end_stop", "max_iterations", "fallback", "left")
#: The loop's modes, by their code.
MODES = ("idle", "learn", "tabular", "network", "pid", "lqr", "manual", "safe", "identify",
         "agent")
PLANTS = ("sim", "firmata")


@dataclass(frozen=True)
class Welcome:
    """What the daemon says about the loop once it has taken the agent."""

    period_s: float
    beam_length_m: float
    setpoint_m: float
    action_limit_rad: float
    goal_lo_m: float
    goal_hi_m: float
    start_min_m: float
    start_max_m: float
    max_iterations: int
    settle_iterations: int
    deadline_misses: int
    clock: int
    plant: str


@dataclass(frozen=True)
class Observation:
    """One period as the loop saw it."""

    period: int
    episode: int
    action_sequence: int
    time_s: float
    position_m: float
    velocity_m_s: float
    angle_rad: float
    reward: float
    iteration: int
    misses_in_row: int
    actions: int
    late: int
    misses: int
    end: str
    mode: str
    fresh: bool
    placing: bool


class AgentError(RuntimeError):
    """An error frame from the daemon: its HTTP-like code and its sentence."""

    def __init__(self, code: int, message: str):
        super().__init__(f"{code}: {message}")
        self.code = code
        self.message = message


def hello(clock: int, settle_ends: bool, end_stops_end: bool, max_iterations: int,
          token: str) -> bytes:
    raw = token.encode()
    if len(raw) >= 128:
        raise ValueError("token: longer than 127 bytes")
    rules = (1 if settle_ends else 0) | (2 if end_stops_end else 0)
    return HELLO_FRAME.pack(MAGIC, HELLO, VERSION, clock, rules, 0, max_iterations, raw)


def reset(seed: int, start_m: float) -> bytes:
    return RESET_FRAME.pack(MAGIC, RESET, VERSION, seed, start_m)


def act(period: int, angle_rad: float) -> bytes:
    return ACT_FRAME.pack(MAGIC, ACT, VERSION, period, angle_rad)


def bye() -> bytes:
    return BYE_FRAME.pack(MAGIC, BYE, VERSION)


def decode(frame: bytes):
    """A Welcome or an Observation; an error frame raises AgentError."""
    if len(frame) < HEADER.size:
        raise AgentError(0, f"a frame of {len(frame)} bytes from the daemon")
    magic, kind, version = HEADER.unpack_from(frame)
    if magic != MAGIC or version != VERSION:
        raise AgentError(0, f"not a qbeam agent frame (magic {magic:#x}, version {version})")
    if kind == ERROR:
        _, _, _, code, _, _, text = ERROR_FRAME.unpack(frame)
        raise AgentError(code, text.split(b"\0", 1)[0].decode(errors="replace"))
    if kind == WELCOME:
        f = WELCOME_FRAME.unpack(frame)
        return Welcome(*f[3:14], clock=f[14], plant=PLANTS[f[15]])
    if kind == OBSERVATION:
        f = OBSERVATION_FRAME.unpack(frame)
        return Observation(*f[3:16], end=ENDS[f[16]], mode=MODES[f[17]], fresh=bool(f[18]),
                           placing=bool(f[19]))
    raise AgentError(0, f"frame type {kind} from the daemon")
