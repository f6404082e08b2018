"""The identification problem: records, parameter layout and the variable-projection residual.

Every model declares which of its parameters the output is linear in (Bouc-Wen:
``c`` and ``alpha``) through ``design(time, displacement, velocity, **nonlinear)``,
which returns ``(offset, basis)`` with ``output = offset + basis @ linear``.  Given
the nonlinear parameters, the linear ones are solved exactly by weighted least
squares (variable projection; Golub & Pereyra, SIAM J. Numer. Anal. 10 (1973) 413,
doi:10.1137/0710036), so the outer trust-region search sees only the nonlinear
parameters (Bouc-Wen: beta and gamma).

Residuals are scaled per record by ``1 / (peak-to-peak(load) * sqrt(n_used))``: the
objective is the sum over records of NRMSE^2, so high-current loops and long
records do not dominate.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..current_laws import LawForm
from ..exceptions import InputError, ModelError, SegmentationError
from ..loops import LoopRecord, RecordSet
from ..loops.cycles import estimate_frequency
from ..models.base import ParameterSpec
from .derived import Tie, law_coefficient_specs
from .jacobian import map_records
from .measurement_filter import METADATA_KEY, centred_moving_average, half_width, parse_moving_average
from .velocity import is_quantised, savgol_displacement, savgol_velocity, velocity_bandwidth

if TYPE_CHECKING:  # pragma: no cover
    from ..models.base import HysteresisModel, ParameterSpec


@dataclass
class PreparedRecord:
    """A record ready for the residual: arrays in SI, the residual mask and weight."""

    test: str
    current: float
    group: int
    time: np.ndarray
    displacement: np.ndarray
    velocity: np.ndarray
    load: np.ndarray
    first: int
    weight: float
    ptp: float
    amplitude: float
    frequency: float | None
    #: width [samples] of the centred moving average the model's output goes through
    #: (:mod:`mrid.fitting.measurement_filter`); 0 when the loops were not smoothed
    smoothing: float = 0.0
    #: end (exclusive) of the samples in the residual; None for the record's end
    stop: int | None = None

    @property
    def used(self) -> slice:
        """The samples in the residual: after the burn-in, before the filter's tail."""
        return slice(self.first, self.time.size if self.stop is None else self.stop)

    @property
    def mask(self) -> np.ndarray:
        """True for the samples in the residual."""
        m = np.zeros(self.time.shape, dtype=bool)
        m[self.used] = True
        return m

    @property
    def n_used(self) -> int:
        """Samples in the residual."""
        used = self.used
        return int(used.stop - used.start)

    def smooth(self, *arrays: np.ndarray):
        """The model outputs (each of shape (n, ...)) as the rig's filter would have left them:
        one array for one, a tuple for several (filtered in one pass); identity when unfiltered.
        A constant (a broadcast offset) is left as it is: its average is itself."""
        if self.smoothing <= 1.0:
            return arrays[0] if len(arrays) == 1 else arrays
        n = self.time.size
        varying = [k for k, a in enumerate(arrays) if not (a.ndim == 1 and a.strides[0] == 0)]
        out = list(arrays)
        if varying:
            flat = [np.asarray(arrays[k], dtype=float).reshape(n, -1) for k in varying]
            done = centred_moving_average(flat[0] if len(flat) == 1 else np.hstack(flat), self.smoothing)
            at = 0
            for k, f in zip(varying, flat, strict=True):
                out[k] = done[:, at:at + f.shape[1]].reshape(arrays[k].shape)
                at += f.shape[1]
        return out[0] if len(out) == 1 else tuple(out)

    def decimated(self, step: int, stop: int | None = None) -> PreparedRecord:
        """Every ``step``-th sample (z depends only on the path, so a coarse path is a
        faithful sketch of the loop for a start grid), up to sample ``stop`` (None: all)."""
        if step <= 1 and (stop is None or stop >= self.time.size):
            return self
        return _with_samples(self, slice(None, stop, step), self.smoothing / step)


def _residual_span(n: int, first: int, smoothing: float) -> tuple[int, int | None]:
    """(first, stop) of the residual on n samples: after ``first`` (the burn-in) and clear of
    the moving average's half-width at both ends (stop None: to the end)."""
    edge = half_width(smoothing)
    return max(first, edge), (n - edge if smoothing > 1.0 else None)


def _with_samples(r: PreparedRecord, pick: slice, smoothing: float) -> PreparedRecord:
    """``r`` on the samples ``pick`` (a step), its residual span and weight recomputed."""
    t = r.time[pick]
    first, stop = _residual_span(t.size, -(-r.first // pick.step), smoothing)
    n_used = (t.size if stop is None else stop) - first
    return PreparedRecord(r.test, r.current, r.group, t, r.displacement[pick], r.velocity[pick], r.load[pick],
                          first, 1.0 / (r.ptp * np.sqrt(max(n_used, 1))), r.ptp, r.amplitude, r.frequency,
                          smoothing, stop)


def _burn_in_start(x: np.ndarray, cycles: float) -> int:
    """First sample after the displacement path has covered ``2 * cycles`` peak-to-peak.

    z starts at 0, which a record that begins mid-motion does not match; after a
    reversal and half a stroke the Bouc-Wen state has forgotten its start, so the
    residual skips the samples before ``2 * cycles`` peak-to-peak of travel.
    """
    if cycles <= 0:
        return 0
    path = np.concatenate(([0.0], np.cumsum(np.abs(np.diff(x)))))
    return int(np.searchsorted(path, 2.0 * cycles * float(np.ptp(x))))


def prepare_records(records: RecordSet | Sequence[LoopRecord], *, velocity: str = "auto",
                    burn_in: float = 0.75, smooth: str = "auto", samples_per_cycle: int | None = None,
                    moving_average: object = "auto",
                    current_decimals: int = 9) -> tuple[list[PreparedRecord], np.ndarray]:
    """Arrays, masks and weights for every record; and the sorted unique currents [A].

    Parameters
    ----------
    records : RecordSet or sequence of LoopRecord
        Measured loops.
    velocity : {"auto", "measured", "savgol"}
        Measured velocity when the record has one (``"auto"``) or always
        (``"measured"``), else a Savitzky-Golay derivative of the displacement.
    burn_in : float
        Path length excluded from the residual at the start of each record, in
        cycles (2 peak-to-peak strokes each).
    smooth : {"auto", "never", "always"}
        Savitzky-Golay smoothing of the displacement before it drives the model:
        ``auto`` smooths quantised (encoder) signals only.
    samples_per_cycle : int, optional
        Decimate each record (after the velocity is computed at the full rate) to
        about this many samples per excitation cycle; None keeps every sample.
    moving_average : "auto", None or a width
        The moving average the loops went through on the rig (displacement and load
        alike), which the model's output then goes through too
        (:mod:`mrid.fitting.measurement_filter`): ``"auto"`` takes each record's
        ``metadata["moving_average"]`` (none when absent), a width (``"0.1cycle"``,
        ``"25ms"``, seconds) applies to every record, None or ``"none"`` to none.
    """
    if samples_per_cycle is not None and samples_per_cycle < 20:
        raise InputError(f"samples_per_cycle must be at least 20, got {samples_per_cycle}")
    if smooth not in ("auto", "never", "always"):
        raise InputError(f"smooth must be 'auto', 'never' or 'always', got {smooth!r}")
    if velocity not in ("auto", "measured", "savgol"):
        raise InputError(f"velocity must be 'auto', 'measured' or 'savgol', got {velocity!r}")
    records = list(records)
    auto = isinstance(moving_average, str) and moving_average.strip().lower() == "auto"
    given = None if auto else parse_moving_average(moving_average)
    currents = np.unique(np.round([r.current for r in records], current_decimals))
    out = []
    for r in records:
        x = r.displacement
        ptp_x = float(np.ptp(x))
        if ptp_x <= 0:
            raise SegmentationError(f"{r.source}: zero displacement amplitude")
        if velocity == "measured" and r.velocity is None:
            raise InputError(f"{r.source}: velocity='measured' but the record has no velocity")
        if getattr(r, "varying_command", False):  # a random test: its bandwidth sets the windows
            freq = r.frequency or velocity_bandwidth(r.time, x)
        else:
            freq = r.frequency or estimate_frequency(r.time, x) or None  # sets filter windows and decimation
        if smooth == "always" or (smooth == "auto" and is_quantised(x)):
            x = savgol_displacement(r.time, x, freq)
        if r.velocity is not None and velocity != "savgol":
            v = np.asarray(r.velocity)
        else:
            v = savgol_velocity(r.time, x, freq)
        t, y = r.time, r.load
        dt = float(np.mean(np.diff(t)))
        width = (parse_moving_average(r.metadata.get(METADATA_KEY), f"{r.source}: metadata moving_average")
                 if auto else given)
        try:
            width_s = width.seconds(freq) if width is not None else 0.0
        except InputError as exc:
            raise InputError(f"{r.source}: {exc}") from None
        smoothing = width_s / dt
        if samples_per_cycle is not None and freq:
            step = int(1.0 / (freq * dt * samples_per_cycle))
            if step > 1:
                t, x, v, y = t[::step], x[::step], v[::step], y[::step]
                smoothing /= step
        first, stop = _residual_span(x.size, _burn_in_start(x, burn_in), smoothing)
        n_used = (x.size if stop is None else stop) - first
        travel = float(np.abs(np.diff(x[first:stop])).sum()) if n_used > 1 else 0.0
        # one full cycle is 2 peak-to-peak strokes; 5 % slack for samples that miss the peaks
        if n_used < 10 or travel < 1.9 * ptp_x:
            tail = (f" and the moving average's ends ({width} = {width_s:.3g} s, half of it at each end)"
                    if smoothing > 1.0 else "")
            raise SegmentationError(f"{r.source}: no full cycle left after the burn-in "
                                    f"({burn_in:g} cycle){tail} for the fit ({travel / (2 * ptp_x):.2g} cycle(s) "
                                    "of travel left)")
        ptp = float(np.ptp(y[first:stop])) or 1.0
        group = int(np.searchsorted(currents, round(r.current, current_decimals)))
        out.append(PreparedRecord(r.test, r.current, group, t, x, v, y, first,
                                  1.0 / (ptp * np.sqrt(n_used)), ptp, 0.5 * ptp_x, freq, smoothing, stop))
    return out, currents


@dataclass
class Layout:
    """Which parameters are fixed, shared, per current, tied or given a law; linear or not.

    ``linear`` and ``nonlinear`` list the *free* names: the model's free parameters
    and the coefficients of laws (``alpha_I0``, ``gamma_Is``, ...), whose specs are
    in ``specs`` too.  Tied and lawed parameters are derived from them at each
    current (:mod:`mrid.fitting.derived`).
    """

    model_class: type[HysteresisModel]
    n_groups: int
    fixed: dict[str, float]
    shared: set[str]
    linear: list[str]
    nonlinear: list[str]
    specs: dict[str, ParameterSpec] = field(default_factory=dict)
    currents: np.ndarray | None = None
    ties: dict[str, Tie] = field(default_factory=dict)
    laws: dict[str, LawForm] = field(default_factory=dict)
    #: parameter -> its law's coefficient names, in coefficient order
    law_coefficients: dict[str, list[str]] = field(default_factory=dict)
    #: the names of the records' load zeros (``f0[<test>]``, one linear column per record,
    #: in record order; :mod:`mrid.fitting.zeros`); empty when the load zero is not per record
    record_zeros: list[str] = field(default_factory=list)

    @classmethod
    def build(cls, model_class: type[HysteresisModel], n_groups: int, shared: Sequence[str] | None,
              fixed: Mapping[str, float] | None, *, per_current: Sequence[str] | None = None,
              constraints: Mapping[str, str] | None = None, laws: Mapping[str, str] | None = None,
              currents: np.ndarray | None = None, record_zeros: Sequence[str] = ()) -> Layout:
        """``record_zeros``: the records' test ids when each record gets its own load zero
        (the model's load offset is then held at 0: the zeros carry it)."""
        specs = {p.name: p for p in model_class.parameters}
        names = list(specs)
        fixed_d = _fixed(model_class, specs, fixed)
        zero_names = _record_zero_names(model_class, record_zeros, fixed, per_current, constraints, laws)
        if zero_names and model_class.load_offset is not None:
            fixed_d[model_class.load_offset] = 0.0
        shared_s = _shared(model_class, specs, shared, per_current)
        if n_groups == 1:
            shared_s = set(names)
        law_d = {n: LawForm(f) for n, f in (laws or {}).items()}
        for n in law_d:
            _check_name(model_class, specs, n, "law")
            if n in fixed_d:
                raise InputError(f"law: {n!r} is fixed; a fixed parameter takes no law (free it: --fix {n}=free)")
        if law_d and currents is None:
            raise InputError("law: the fit's currents are needed to build the laws")
        derived = set(law_d) | set(constraints or {})
        free_nl = [n for n in names if n not in fixed_d and n not in model_class.linear]
        ties = {}
        for n, expr in (constraints or {}).items():
            _check_name(model_class, specs, n, "constraint")
            if n in model_class.linear:
                raise InputError(f"constraint: {n!r} is solved by linear least squares; only nonlinear "
                                 f"parameters ({', '.join(free_nl)}) can be tied")
            if n in law_d:
                raise InputError(f"constraint: {n!r} has a law; give it a law or a tie, not both")
            ties[n] = Tie.parse(n, expr, {m for m in free_nl if m not in ties and m != n
                                          and m not in (constraints or {})})
        linear = [n for n in model_class.linear if n not in fixed_d and n not in derived]
        nonlinear = [n for n in free_nl if n not in derived]
        law_coefs: dict[str, list[str]] = {}
        for n, law in law_d.items():
            for spec, is_lin in law_coefficient_specs(n, law, specs[n], currents, n in model_class.linear):
                specs[spec.name] = spec
                shared_s.add(spec.name)
                (linear if is_lin else nonlinear).append(spec.name)
                law_coefs.setdefault(n, []).append(spec.name)
        shared_s -= set(law_d)
        shared_s -= {n for n, t in ties.items() if not set(t.names) <= shared_s}
        for n in zero_names:
            specs[n] = ParameterSpec(n, "N*m", 0.0, -np.inf, np.inf, 1.0, False, "load zero of one record")
        return cls(model_class, n_groups, fixed_d, shared_s, linear, nonlinear, specs,
                   None if currents is None else np.asarray(currents, dtype=float), ties, law_d, law_coefs,
                   zero_names)

    @property
    def coefficient_names(self) -> set[str]:
        """Names of the law coefficients (free values that are not model parameters)."""
        return {c for cs in self.law_coefficients.values() for c in cs}

    # --- the nonlinear vector theta -------------------------------------------------------
    def _slots(self, names: list[str]) -> list[tuple[str, int | None]]:
        """(name, group or None if shared) for every value of the named parameters, in order."""
        slots: list[tuple[str, int | None]] = []
        for n in names:
            slots += [(n, None)] if n in self.shared else [(n, g) for g in range(self.n_groups)]
        return slots

    def theta_slots(self) -> list[tuple[str, int | None]]:
        """Slots of the nonlinear vector theta (searched by trust-region least squares)."""
        return self._slots(self.nonlinear)

    def lambda_slots(self) -> list[tuple[str, int | None]]:
        """Slots of the linear coefficients (solved exactly inside the residual); the
        records' load zeros, when fitted, last."""
        return self._slots(self.linear) + [(n, None) for n in self.record_zeros]

    def law_value(self, name: str, group: int, coefficient_values: Mapping[str, float]) -> float:
        """A lawed parameter's value at one current group, from its coefficients' values."""
        coefs = [coefficient_values[c] for c in self.law_coefficients[name]]
        return float(self.laws[name].value(self.currents[group], coefs))

    def values_per_group(self, theta: Mapping[tuple[str, int | None], float],
                         lam: np.ndarray) -> dict[str, np.ndarray]:
        """Every model parameter's value at every current group (fixed and shared ones repeat) [SI]."""
        lam_d = dict(zip(self.lambda_slots(), (float(v) for v in lam), strict=True))
        free = {**theta, **lam_d}
        coef = {n: free[(n, None)] for names in self.law_coefficients.values() for n in names}
        out = {}
        for n in self.model_class.parameter_names():
            if n in self.fixed:
                out[n] = np.full(self.n_groups, self.fixed[n])
            elif n in self.laws:
                out[n] = np.array([self.law_value(n, g, coef) for g in range(self.n_groups)])
            elif n not in self.ties:
                keys = [(n, None)] * self.n_groups if n in self.shared else [(n, g) for g in range(self.n_groups)]
                out[n] = np.array([free[k] for k in keys])
        for n, tie in self.ties.items():
            out[n] = np.array([tie.evaluate({m: out[m][g] for m in tie.names}) for g in range(self.n_groups)])
        return {n: out[n] for n in self.model_class.parameter_names()}

    def nonlinear_for_group(self, theta_values: Mapping[tuple[str, int | None], float], group: int) -> dict[str, float]:
        """Fixed and nonlinear model-parameter values that apply to one current group."""
        out = dict(self.fixed)
        model_linear = self.model_class.linear
        coefficients = self.coefficient_names if self.laws else ()
        for n in self.nonlinear:
            if n not in coefficients:
                out[n] = theta_values[(n, None)] if n in self.shared else theta_values[(n, group)]
        if self.laws:
            coef = {n: theta_values[(n, None)] for n in self.nonlinear if (n, None) in theta_values}
            for n in self.laws:
                if n not in model_linear:
                    out[n] = self.law_value(n, group, coef)
        for n, tie in self.ties.items():
            out[n] = tie.evaluate(out)
        return out


def _record_zero_names(model_class: type, tests: Sequence[str], fixed, per_current, constraints,
                       laws) -> list[str]:
    """``f0[<test>]`` per record (``#k`` added to a repeated test id); the model's load
    offset may then be neither fixed, per current, tied nor lawed (the zeros replace it)."""
    offset = model_class.load_offset
    if tests and offset is not None:
        for what, given in (("fixed", fixed), ("per_current", per_current), ("constraint", constraints),
                            ("law", laws)):
            if offset in (given or ()):
                raise InputError(f"per_record: a load zero per record replaces {model_class.name}'s offset "
                                 f"{offset!r}, which is also given as {what}; give one or the other")
    names: list[str] = []
    for k, test in enumerate(tests):
        name = f"f0[{test}]"
        names.append(name if name not in names else f"f0[{test}#{k}]")
    return names


def _check_name(model_class: type[HysteresisModel], specs: Mapping, name: str, what: str) -> None:
    if name not in specs:
        raise InputError(f"{what}: {name!r} is not a parameter of model {model_class.name!r} "
                         f"(its parameters: {', '.join(specs)})")


def _fixed(model_class: type[HysteresisModel], specs: Mapping,
           fixed: Mapping[str, float | None] | None) -> dict[str, float]:
    """The model's gauge, updated by the user's ``fixed`` (None frees a gauge default)."""
    fixed_d = {k: float(v) for k, v in model_class.gauge.items()}
    for k, v in (fixed or {}).items():
        _check_name(model_class, specs, k, "fixed")
        if v is None:
            fixed_d.pop(k, None)
        else:
            try:
                fixed_d[k] = specs[k].check(v, model_class.__name__)
            except InputError as exc:  # a non-finite value or one outside the bounds
                raise InputError(f"fixed: {exc}") from None
    return fixed_d


def _shared(model_class: type[HysteresisModel], specs: Mapping, shared: Sequence[str] | None,
            per_current: Sequence[str] | None) -> set[str]:
    """Parameters with one value for all currents: the model's default or ``shared``, minus ``per_current``."""
    names = list(specs)
    for label, given in (("shared", shared), ("per_current", per_current)):
        unknown = sorted(set(given or ()) - set(names))
        if unknown:
            raise InputError(f"{label}: {', '.join(map(repr, unknown))} is not a parameter of model "
                             f"{model_class.name!r} (its parameters: {', '.join(names)})")
    out = {n for n, p in specs.items() if not p.per_current} if shared is None else set(shared)
    return out - set(per_current or ())


class VarProProblem:
    """The variable-projection residual for a model over a set of prepared records."""

    def __init__(self, layout: Layout, records: list[PreparedRecord],
                 design_options: Mapping[str, object] | None = None):
        self.layout = layout
        self.records = records
        #: extra keywords of the model's ``design`` / ``design_sensitivities`` (a sketch's
        #: looser integrator tolerance, :attr:`~mrid.models.HysteresisModel.search_options`)
        self.design_options = dict(design_options or {})
        if layout.record_zeros and len(layout.record_zeros) != len(records):
            raise ValueError(f"the layout has {len(layout.record_zeros)} record zeros for {len(records)} records")
        self.theta_slots = layout.theta_slots()
        self.lambda_slots = layout.lambda_slots()
        self._lam_index = {s: k for k, s in enumerate(self.lambda_slots)}
        #: per record, the global columns of the linear coefficients its basis columns fit, and
        #: for each of the model's linear parameters the (local column, law, coefficient) it feeds
        self.columns, self._feeds = [], []
        for r in records:
            cols: list[int] = []
            feeds = []
            for n in layout.model_class.linear:
                if n in layout.fixed:
                    feeds.append([])
                    continue
                names = [c for c in layout.law_coefficients.get(n, [n]) if c in layout.linear]
                entry = []
                for k, c in enumerate(names):
                    col = self._lam_index[(c, None) if c in layout.shared else (c, r.group)]
                    if col not in cols:
                        cols.append(col)
                    entry.append((cols.index(col), n if n in layout.laws else None, k))
                feeds.append(entry)
            if layout.record_zeros:  # the record's own load zero: a column of ones, last
                cols.append(self._lam_index[(layout.record_zeros[len(self.columns)], None)])
            self.columns.append(np.array(cols, dtype=int))
            self._feeds.append(feeds)
        self._static_mix = None
        self._static_mix = [self._mix(k, {}) for k in range(len(records))] if not layout.laws else None
        # a mix that is the identity selects every design column as is: no product needed
        self._identity_mix = [m is not None and m.shape[0] == m.shape[1] and np.array_equal(m, np.eye(m.shape[0]))
                              for m in (self._static_mix or [None] * len(records))]
        self._blocks = [np.ix_(c, c) for c in self.columns]
        self.n_residuals = int(sum(r.n_used for r in records))
        specs = layout.specs
        self._lam_lower = np.array([float(specs[n].lower) for n, _ in self.lambda_slots])
        self._lam_upper = np.array([float(specs[n].upper) for n, _ in self.lambda_slots])
        self.n_evaluations = 0
        #: what the model keeps between evaluations of these records (``design_records``)
        self._model_cache: dict = {}

    def _mix(self, k: int, theta: Mapping[tuple[str, int | None], float]) -> np.ndarray:
        """(model's linear parameters x record k's columns): their values = mix @ lam[columns[k]]."""
        if not self.layout.laws and self._static_mix is not None:
            return self._static_mix[k]  # no law: a fixed selection of the design's columns
        layout = self.layout
        mix = np.zeros((len(self._feeds[k]), self.columns[k].size - bool(layout.record_zeros)))
        for j, entry in enumerate(self._feeds[k]):
            for col, law, kk in entry:
                if law is None:
                    mix[j, col] = 1.0
                    continue
                form = layout.laws[law]
                names = layout.law_coefficients[law]
                nl = {i: theta[(c, None)] for i, c in enumerate(names) if not form.linear[i]}
                mix[j, col] = form.weights(layout.currents[self.records[k].group], nl)[kk]
        return mix

    def _nonlinear_only(self, theta: Mapping[tuple[str, int | None], float], group: int) -> dict[str, float]:
        linear = self.layout.model_class.linear
        return {k: v for k, v in self.layout.nonlinear_for_group(theta, group).items() if k not in linear}

    def _finish(self, k: int, r: PreparedRecord, out: Any, theta: Mapping[tuple[str, int | None], float]):
        """(record, offset, basis of its columns) from a model's ``(offset, basis)`` (None: a wall)."""
        n = r.time.size
        linear_names = list(self.layout.model_class.linear)
        if out is None:
            offset, basis = np.full(n, np.nan), np.zeros((n, len(linear_names)))
        else:
            offset, basis = out
        offset, basis = r.smooth(np.broadcast_to(np.asarray(offset, dtype=float), (n,)),
                                 np.asarray(basis, dtype=float).reshape(n, -1))
        # fixed linear parameters move into the offset
        for j, name in enumerate(linear_names):
            if name in self.layout.fixed:
                offset = offset + basis[:, j] * self.layout.fixed[name]
        return r, offset, self.with_zero(basis if self._identity_mix[k] else basis @ self._mix(k, theta))

    def with_zero(self, basis: np.ndarray) -> np.ndarray:
        """A record's basis with its load zero's column of ones appended, when zeros are per record."""
        if not self.layout.record_zeros:
            return basis
        return np.column_stack([basis, np.ones(basis.shape[0])])

    def _designs(self, theta: Mapping[tuple[str, int | None], float]):
        model = self.layout.model_class
        params = [self._nonlinear_only(theta, r.group) for r in self.records]
        params_of = {id(r): p for r, p in zip(self.records, params, strict=True)}

        def design(r):
            try:
                return model.design(r.time, r.displacement, r.velocity, **params_of[id(r)],
                                    **self.design_options)
            except (ModelError, ZeroDivisionError, FloatingPointError):  # outside the admissible set: a wall
                return None

        if model.designs_records_together(params[0]):  # the model shares work between records
            outs = model.design_records([(r.time, r.displacement, r.velocity) for r in self.records],
                                        params, self._model_cache, **self.design_options)
        else:  # issue 12: records on a thread pool where it pays (the kernels release the GIL)
            outs = map_records(design, self.records)
        for k, (r, out) in enumerate(zip(self.records, outs, strict=True)):
            yield self._finish(k, r, out, theta)

    def costs(self, thetas: Sequence[Mapping[tuple[str, int | None], float]]) -> np.ndarray:
        """:meth:`cost` at many points (the start grid): each record's model outputs at all
        points in one call of the model's ``design_many``, which may share work between them."""
        model = self.layout.model_class
        per_record = [model.design_many(r.time, r.displacement, r.velocity,
                                        [self._nonlinear_only(th, r.group) for th in thetas],
                                        **self.design_options) for r in self.records]
        out = np.empty(len(thetas))
        for j, theta in enumerate(thetas):
            self.n_evaluations += 1
            designs = [self._finish(k, r, per_record[k][j], theta) for k, r in enumerate(self.records)]
            lam, designs = self.solve(theta, designs)
            res = np.full(self.n_residuals, 1e3) if lam is None else self.residual_from(lam, designs)
            out[j] = float(res @ res)
        return out

    def solve(self, theta: Mapping[tuple[str, int | None], float], designs=None):
        """Linear coefficients and the per-record (offset, basis) at given nonlinear values.

        ``designs``, optional: the per-record ``(record, offset, basis)`` already computed
        (the exact Jacobian, :mod:`mrid.fitting.jacobian`, gets them with its tangents).
        """
        m = len(self.lambda_slots)
        normal = np.zeros((m, m))
        rhs = np.zeros(m)
        source = self._designs(theta) if designs is None else designs
        designs = []
        for k, (r, offset, basis) in enumerate(source):
            if not (np.all(np.isfinite(offset)) and np.all(np.isfinite(basis))):
                return None, None
            w2 = r.weight * r.weight
            b = basis[r.used]
            res = r.load[r.used] - offset[r.used]
            normal[self._blocks[k]] += w2 * (b.T @ b)
            rhs[self.columns[k]] += w2 * (b.T @ res)
            designs.append((offset, basis))
        if m == 0:
            return np.zeros(0), designs
        if not (np.all(np.isfinite(normal)) and np.all(np.isfinite(rhs))):
            return None, None  # overflowed products: LAPACK on inf/NaN can spin, never call it
        # column scaling keeps the normal equations well conditioned
        scale = np.sqrt(np.diag(normal))
        scale[scale == 0] = 1.0
        m_s, r_s = normal / np.outer(scale, scale), rhs / scale
        lam_s, *_ = np.linalg.lstsq(m_s, r_s, rcond=1e-13)
        lam = lam_s / scale
        if np.any(lam < self._lam_lower) or np.any(lam > self._lam_upper):
            lam = self._bounded(m_s, r_s, scale)
        return lam, designs

    def _bounded(self, m_s: np.ndarray, r_s: np.ndarray, scale: np.ndarray) -> np.ndarray:
        """Linear coefficients within the model's bounds (e.g. alpha, c >= 0).

        The weighted least-squares problem is the quadratic x^T M x - 2 r^T x; with
        M = L L^T it is ||L^T x - L^-1 r||^2, solved with bounds by
        :func:`scipy.optimize.lsq_linear` (a few columns, so this is cheap).
        """
        from scipy.optimize import lsq_linear

        w, vecs = np.linalg.eigh(m_s)
        w = np.clip(w, 1e-13 * max(float(w.max()), 1e-300), None)
        a = (vecs * np.sqrt(w)).T  # a^T a = M
        b = (vecs.T @ r_s) / np.sqrt(w)
        sol = lsq_linear(a, b, bounds=(self._lam_lower * scale, self._lam_upper * scale), method="bvls")
        return sol.x / scale

    def residual_from(self, lam: np.ndarray, designs) -> np.ndarray:
        """Weighted residual vector (measured - model) over the masked samples."""
        out = np.empty(self.n_residuals)
        at = 0
        for k, r in enumerate(self.records):
            offset, basis = designs[k]
            f = r.used
            part = out[at:at + r.n_used]
            at += part.size
            if lam.size:
                np.matmul(basis[f], lam[self.columns[k]], out=part)
                part += offset[f]
            else:
                part[:] = offset[f]
            np.subtract(r.load[f], part, out=part)
            part *= r.weight
        return out

    def residual(self, theta: Mapping[tuple[str, int | None], float]) -> np.ndarray:
        """The projected residual: linear parameters solved exactly at these nonlinear values."""
        self.n_evaluations += 1
        lam, designs = self.solve(theta)
        if lam is None:
            return np.full(self.n_residuals, 1e3)  # non-finite model output: a wall, not NaN
        return self.residual_from(lam, designs)

    def cost(self, theta: Mapping[tuple[str, int | None], float]) -> float:
        """Sum over records of NRMSE^2 (half the squared norm of the residual x 2)."""
        r = self.residual(theta)
        return float(r @ r)

    def predictions(self, theta: Mapping[tuple[str, int | None], float]):
        """Linear coefficients and the model output of every record (full length)."""
        lam, designs = self.solve(theta)
        if lam is None:
            raise FloatingPointError("model output is not finite")
        preds = []
        for k, _r in enumerate(self.records):
            offset, basis = designs[k]
            preds.append(offset + basis @ lam[self.columns[k]] if lam.size else offset)
        return lam, preds
