"""The seed's evaluation trajectories (Section 3.2, Fig. 6) as sequences of events.

A trajectory is a list of *events*: moves of the reference to a new target (a step or
a harmonic segment) and disturbance torque pulses.  Metrics are computed per event
over its window (from its start to the start of the next event or the end):
overshoot and settling time per move, peak deviation and recovery time per pulse.

What the seed leaves open, and mrid's default choice (each one an argument):

- step: 10 deg at t = 0, simulated for 5 s;
- pick-and-place: "harmonic signal with an amplitude of 10 deg and a frequency of
  1.3 Hz and two-second dwells at 10 and -10 deg".  mrid: the reference is the sine
  ``10*sin(2*pi*1.3*t)`` with a 2 s dwell inserted at every peak; starting from 0 the
  first move is the quarter period to +10 deg (0.19 s), the next ones are half periods
  (0.38 s) between +10 and -10 deg; 4 moves by default;
- stair: levels and dwell not given (Fig. 6(c) only).  mrid's default: steps through
  +10, -10, +10, -10 deg with 2 s dwells, which makes its moves as large as
  pick-and-place's, consistent with the near-equal average overshoots of Table 2
  (9.64 and 9.53 deg); any levels can be given;
- disturbance: "an external torque during the steady state at two seconds and three
  seconds".  mrid: the 10 deg step, then rectangular torque pulses at 2 s and 3 s of
  +/-``pulse_torque`` lasting ``pulse_duration``; size and length are not in the seed.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..exceptions import InputError
from ..units import RAD_PER_DEG
from . import _kernel as K


@dataclass(frozen=True)
class Event:
    """One move of the reference or one disturbance pulse (SI).

    Attributes
    ----------
    kind : {"move", "pulse"}
    start : float
        Start time [s].
    origin, target : float
        Position before and after the move [rad] (for a pulse: the held target).
    duration : float
        Duration of the moving part [s]; 0 for a step.  For a pulse: its length [s].
    center, amplitude, omega, phase : float
        Reference during a harmonic move: ``center + amplitude*sin(omega*tau + phase)``
        [rad, rad, rad/s, rad], tau the time since the start.
    torque : float
        Pulse torque on the arm [N*m].
    """

    kind: str
    start: float
    origin: float
    target: float
    duration: float = 0.0
    center: float = 0.0
    amplitude: float = 0.0
    omega: float = 0.0
    phase: float = 0.0
    torque: float = 0.0


@dataclass(frozen=True)
class Trajectory:
    """A named sequence of events and a duration.

    Attributes
    ----------
    name : str
    events : tuple of Event
        Sorted by start time; the first is a move starting at 0 s.
    duration : float
        Simulated time [s].
    settings : dict
        The builder's arguments, for reports.
    """

    name: str
    events: tuple[Event, ...]
    duration: float
    settings: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.events or self.events[0].kind != "move" or self.events[0].start != 0.0:
            raise InputError("a trajectory must begin with a move at t = 0 s")
        starts = [e.start for e in self.events]
        if any(b <= a for a, b in zip(starts, starts[1:], strict=False)):
            raise InputError("trajectory events must have increasing start times")
        for e, nxt in zip(self.events, [*self.events[1:], None], strict=True):
            end = self.duration if nxt is None else nxt.start
            if e.start + e.duration > end + 1e-12:
                raise InputError(f"event at {e.start:g} s lasts beyond the next event / the end")
        if not self.duration > 0.0:
            raise InputError(f"duration must be > 0 [s], got {self.duration!r}")

    @property
    def start_position(self) -> float:
        """Position at t = 0 [rad]."""
        return self.events[0].origin

    @property
    def moves(self) -> list[int]:
        """Indices of the move events."""
        return [i for i, e in enumerate(self.events) if e.kind == "move"]

    @property
    def pulses(self) -> list[int]:
        """Indices of the pulse events."""
        return [i for i, e in enumerate(self.events) if e.kind == "pulse"]

    def event_array(self, dt: float) -> np.ndarray:
        """The (n_events, NE) float array the kernel reads, for a step ``dt`` [s]."""
        ev = np.zeros((len(self.events), K.NE))
        last_move: Event | None = None
        for i, e in enumerate(self.events):
            if e.kind == "move":
                last_move = e
            assert last_move is not None
            k0 = math.ceil(e.start / dt - 1e-9)
            ev[i, K.E_T0] = e.start
            ev[i, K.E_K0] = k0
            ev[i, K.E_KIND] = K.MOVE if e.kind == "move" else K.PULSE
            ev[i, K.E_FROM] = e.origin
            ev[i, K.E_TARGET] = e.target
            ev[i, K.E_CENTER] = e.center if e.kind == "move" else e.target
            ev[i, K.E_AMP] = e.amplitude if e.kind == "move" else 0.0
            ev[i, K.E_OMEGA] = e.omega
            ev[i, K.E_PHASE] = e.phase
            ev[i, K.E_TMOVE] = e.duration if e.kind == "move" else 0.0
            ev[i, K.E_TORQUE] = e.torque
            ev[i, K.E_K1] = k0 + round(e.duration / dt) if e.kind == "pulse" else k0
            ev[i, K.E_REF_TARGET] = abs(last_move.target)
            ev[i, K.E_REF_MOVE] = abs(last_move.target - last_move.origin)
        return ev

    def reference(self, t: np.ndarray) -> np.ndarray:
        """Reference position at times ``t`` [rad] (for plots and tests)."""
        t = np.asarray(t, dtype=float)
        out = np.full(t.shape, self.start_position)
        for e in self.events:
            if e.kind != "move":
                continue
            tau = t - e.start
            on = tau >= 0.0
            moving = on & (tau < e.duration)
            out[on] = e.target
            out[moving] = e.center + e.amplitude * np.sin(e.omega * tau[moving] + e.phase)
        return out


def _step_move(start: float, origin: float, target: float) -> Event:
    return Event("move", start, origin, target, 0.0, center=target)


def step(target_deg: float = 10.0, duration: float = 5.0, start_deg: float = 0.0) -> Trajectory:
    """The seed's step trajectory (Fig. 6(a)): a step from ``start_deg`` to ``target_deg`` at 0 s.

    Parameters
    ----------
    target_deg : float
        Target [deg].  Seed: 10.
    duration : float
        Simulated time [s].
    start_deg : float
        Initial position [deg].
    """
    ev = (_step_move(0.0, start_deg * RAD_PER_DEG, target_deg * RAD_PER_DEG),)
    return Trajectory("step", ev, float(duration), {"target_deg": target_deg, "duration": duration})


def pick_and_place(
    amplitude_deg: float = 10.0,
    frequency_hz: float = 1.3,
    dwell_s: float = 2.0,
    n_moves: int = 4,
    start_deg: float = 0.0,
) -> Trajectory:
    """The seed's pick-and-place trajectory (Fig. 6(b)): harmonic moves with dwells.

    Parameters
    ----------
    amplitude_deg : float
        Amplitude of the harmonic [deg]; the dwells are at +/- this.  Seed: 10.
    frequency_hz : float
        Frequency of the harmonic [Hz].  Seed: 1.3.
    dwell_s : float
        Dwell at each end [s].  Seed: 2.
    n_moves : int
        Number of moves (first to +amplitude, then alternating).
    start_deg : float
        Initial position [deg]: 0 (first move a quarter period) or -amplitude (every
        move a half period).
    """
    if n_moves < 1:
        raise InputError(f"n_moves must be >= 1, got {n_moves!r}")
    if not (frequency_hz > 0.0 and dwell_s > 0.0):
        raise InputError("frequency_hz and dwell_s must be > 0")
    amp = amplitude_deg * RAD_PER_DEG
    omega = 2.0 * math.pi * frequency_hz
    t = 0.0
    pos = start_deg * RAD_PER_DEG
    events = []
    for i in range(n_moves):
        target = amp if i % 2 == 0 else -amp
        if i == 0 and abs(pos) < 1e-15:
            dur = 0.25 / frequency_hz
            events.append(
                Event("move", t, pos, target, dur, center=0.0, amplitude=target, omega=omega)
            )
        else:
            dur = 0.5 / frequency_hz
            center = 0.5 * (pos + target)
            half = 0.5 * (pos - target)
            events.append(
                Event(
                    "move",
                    t,
                    pos,
                    target,
                    dur,
                    center=center,
                    amplitude=half,
                    omega=omega,
                    phase=math.pi / 2,
                )
            )
        t += dur + dwell_s
        pos = target
    settings = {
        "amplitude_deg": amplitude_deg,
        "frequency_hz": frequency_hz,
        "dwell_s": dwell_s,
        "n_moves": n_moves,
        "start_deg": start_deg,
    }
    return Trajectory("pick-and-place", tuple(events), t, settings)


def stair(
    levels_deg: Sequence[float] = (10.0, -10.0, 10.0, -10.0),
    dwell_s: float = 2.0,
    start_deg: float = 0.0,
) -> Trajectory:
    """A stair trajectory (Fig. 6(c)): steps through ``levels_deg``, ``dwell_s`` apart.

    Parameters
    ----------
    levels_deg : sequence of float
        Successive targets [deg].  The seed does not give them; see the module notes.
    dwell_s : float
        Time on each level [s].
    start_deg : float
        Initial position [deg].
    """
    levels = [float(x) for x in levels_deg]
    if not levels:
        raise InputError("levels_deg must not be empty")
    if not dwell_s > 0.0:
        raise InputError(f"dwell_s must be > 0 [s], got {dwell_s!r}")
    pos = start_deg * RAD_PER_DEG
    events = []
    for i, lev in enumerate(levels):
        events.append(_step_move(i * dwell_s, pos, lev * RAD_PER_DEG))
        pos = lev * RAD_PER_DEG
    settings = {"levels_deg": tuple(levels), "dwell_s": dwell_s, "start_deg": start_deg}
    return Trajectory("stair", tuple(events), dwell_s * len(levels), settings)


def disturbance(
    target_deg: float = 10.0,
    pulse_times: Sequence[float] = (2.0, 3.0),
    pulse_torque: float | Sequence[float] = (5.0, -5.0),
    pulse_duration: float = 0.05,
    duration: float = 5.0,
) -> Trajectory:
    """The external-disturbance case (Fig. 6(d)): a step, then torque pulses while holding.

    Parameters
    ----------
    target_deg : float
        Held position, reached by a step at 0 s [deg].  Seed: 10.
    pulse_times : sequence of float
        Start times of the pulses [s].  Seed: 2 and 3.
    pulse_torque : float or sequence of float
        Torque of each pulse on the arm [N*m] (one value: the same for all).  Not in
        the seed.
    pulse_duration : float
        Length of each pulse [s].  Not in the seed.
    duration : float
        Simulated time [s].
    """
    times = [float(x) for x in pulse_times]
    torques = (
        [float(pulse_torque)] * len(times)
        if np.isscalar(pulse_torque)
        else [float(x) for x in pulse_torque]  # type: ignore[union-attr]
    )
    if len(torques) != len(times):
        raise InputError("pulse_torque must be one value or one per pulse time")
    if not pulse_duration > 0.0:
        raise InputError(f"pulse_duration must be > 0 [s], got {pulse_duration!r}")
    tgt = target_deg * RAD_PER_DEG
    events = [_step_move(0.0, 0.0, tgt)]
    for t0, tq in zip(times, torques, strict=True):
        events.append(Event("pulse", t0, tgt, tgt, pulse_duration, center=tgt, torque=tq))
    settings = {
        "target_deg": target_deg,
        "pulse_times": tuple(times),
        "pulse_torque": tuple(torques),
        "pulse_duration": pulse_duration,
        "duration": duration,
    }
    return Trajectory("disturbance", tuple(events), float(duration), settings)


#: scenario name -> builder
BUILDERS = {
    "step": step,
    "pick-and-place": pick_and_place,
    "stair": stair,
    "disturbance": disturbance,
}
SCENARIOS = tuple(BUILDERS)


def build(name: str, **settings: Any) -> Trajectory:
    """Build a trajectory by scenario name; InputError for an unknown name."""
    try:
        builder = BUILDERS[name]
    except KeyError:
        raise InputError(
            f"unknown scenario {name!r} (expected one of {', '.join(SCENARIOS)})"
        ) from None
    return builder(**settings)
