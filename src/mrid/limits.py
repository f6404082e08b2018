"""What mrid accepts at its input boundary: file kinds, sizes, nesting and number ranges.

Every reader calls these checks once, where it opens a file and where it has parsed
the columns into arrays, so no numerics ever see a FIFO, a 16 GiB "small" HDF5
dataset, a JSON nested 100 000 deep or a velocity of 1e200.  Each check raises an
:class:`~mrid.exceptions.InputError` subclass (exit status 2) whose one-line message
names the file, the field and the limit.  The limits are documented in
``docs/limits.md``.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import re
import stat
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

try:  # the regex parser of the standard library (``re._parser`` since Python 3.11)
    from re import _constants as _sre
    from re import _parser as _sre_parser
except ImportError:  # pragma: no cover - Python 3.10
    import sre_constants as _sre  # type: ignore[no-redef]
    import sre_parse as _sre_parser  # type: ignore[no-redef]

from .exceptions import InputError, MemoryLimitError

#: largest magnitude of any sample or table value in SI units [SI]
MAX_ABS_SI = 1e12
#: smallest peak |value| of a record's displacement and load [SI]: below it, a column is zero
MIN_PEAK_SI = 1e-12
#: smallest time step between samples [s]
MIN_TIME_STEP = 1e-9
#: smallest step between two currents of a parameter table [A] (a fit rounds currents to 1 nA)
MIN_CURRENT_STEP = 1e-9
#: largest parameter-table file [bytes]
MAX_TABLE_BYTES = 16 * 2**20
#: largest HDF5 dataset, as declared by the file (before anything is read) [bytes]
MAX_DATASET_BYTES = 2**30
#: most numbers one loop file may hold, as float64: the sum over every dataset an HDF5
#: file declares (before anything is read), or every cell of a delimited file [bytes]
MAX_FILE_VALUES_BYTES = 2**30
#: memory reading one value (cell) of a delimited loop file costs at its peak [bytes]: by
#: pandas' C engine (10 million rows x 4 columns peaked at 740 MB resident) and by its
#: Arrow engine (2 million rows x 4 columns at 410 MB)
CSV_BYTES_PER_VALUE = 24
CSV_ARROW_BYTES_PER_VALUE = 52
#: the same for an HDF5 dataset value (float64 read, converted to SI, kept in the record) [bytes]
HDF5_BYTES_PER_VALUE = 24
#: longest text attribute of an HDF5 file mrid reads (metadata, units, header, test) [bytes]
MAX_ATTRIBUTE_BYTES = 2**20
#: largest CSV header line [bytes] (the csv module stops at 128 KiB)
MAX_HEADER_BYTES = 64 * 2**10
#: longest data line of a whitespace-separated rig file [bytes]
MAX_LINE_BYTES = 2**20
#: deepest nesting of JSON arrays/objects (tables, metadata)
MAX_JSON_DEPTH = 64
#: most parameter sets drawn from a fit's covariance (``predict``/``validate --samples``)
MAX_SAMPLES = 10_000
#: largest ensemble of predictions held at once (sets x samples of the records, float64) [bytes]
MAX_ENSEMBLE_BYTES = 2**28

_KINDS = ((stat.S_ISFIFO, "a FIFO (named pipe)"), (stat.S_ISCHR, "a character device"),
          (stat.S_ISBLK, "a block device"), (stat.S_ISSOCK, "a socket"),
          (stat.S_ISDIR, "a directory"))


def regular_file(path: str | os.PathLike[str], error: type[InputError] = InputError,
                 max_bytes: int | None = None) -> Path:
    """``path`` as a Path when it is a regular, non-empty file (at most ``max_bytes``).

    Checked with ``stat`` before anything opens the file, so a FIFO or a device never
    blocks or streams forever.

    Raises
    ------
    InputError (or ``error``)
        Missing path, a FIFO, device, socket or directory, an empty or oversized file.
    """
    if not os.fspath(path).strip():  # Path("") is ".", the current folder
        raise error(f"{os.fspath(path)!r}: an empty path names no file")
    p = Path(path)
    try:
        st = p.stat()
    except FileNotFoundError:
        raise error(f"{p}: no such file") from None
    except OSError as exc:  # a symlink loop, a name too long, ...
        raise error(f"{p}: cannot be read ({exc.strerror or exc})") from None
    if not stat.S_ISREG(st.st_mode):
        what = next((name for test, name in _KINDS if test(st.st_mode)), "not a regular file")
        raise error(f"{p}: is {what}, not a regular file")
    if st.st_size == 0:
        raise error(f"{p}: empty file")
    if max_bytes is not None and st.st_size > max_bytes:
        raise error(f"{p}: {st.st_size} bytes is larger than the {max_bytes} bytes mrid reads "
                    "for this kind of file (see docs/limits.md)")
    return p


def is_special(path: str | os.PathLike[str]) -> bool:
    """True for an existing FIFO, device or socket (anything neither a file nor a folder)."""
    try:
        mode = os.stat(path).st_mode
    except OSError:
        return False
    return not (stat.S_ISREG(mode) or stat.S_ISDIR(mode))


def max_line_bytes(path: str | os.PathLike[str], limit: int = MAX_LINE_BYTES,
                   error: type[InputError] = InputError) -> None:
    """Refuse a text file with a line longer than ``limit`` bytes (read in 4 MiB blocks)."""
    run = 0  # bytes since the last newline, carried across blocks
    line = 1
    with open(path, "rb") as fh:
        while block := fh.read(4 * 2**20):
            ends = np.flatnonzero(np.frombuffer(block, dtype=np.uint8) == 10)
            if ends.size == 0:
                run += len(block)
            else:
                lengths = np.diff(ends, prepend=-1) - 1
                lengths[0] += run
                if lengths.max() > limit:
                    k = int(np.argmax(lengths > limit))
                    raise error(f"{path}: line {line + k} is {int(lengths[k])} bytes long, more than "
                                f"the {limit} bytes mrid reads per line (not a line-based text file?)")
                line += ends.size
                run = len(block) - int(ends[-1]) - 1
            if run > limit:
                raise error(f"{path}: line {line} is longer than the {limit} bytes mrid reads per "
                            "line (not a line-based text file?)")


def header_line_within(path: str | os.PathLike[str], where: str, limit: int = MAX_HEADER_BYTES,
                       error: type[InputError] = InputError, max_lines: int = 10_000) -> None:
    """Refuse a text file whose first content line (not blank, not ``#``) exceeds ``limit`` bytes.

    Read with bounded ``readline`` calls, so a 10 MB first line is never held whole;
    comment lines above the header count too (one of 10 MB is no comment).
    """
    with open(path, "rb") as fh:
        for number in range(1, max_lines + 1):
            line = fh.readline(limit + 3)
            if number == 1:
                line = line.removeprefix(b"\xef\xbb\xbf")
            if len(line.rstrip(b"\r\n")) > limit:
                raise error(f"{where}: line {number} is longer than the {limit} bytes mrid reads in a "
                            "header line (not a delimited text file?)")
            text = line.strip()
            if not line or (text and not text.startswith(b"#")):
                return


def json_loads(text: str, source: str, error: type[InputError] = InputError,
               max_depth: int = MAX_JSON_DEPTH) -> Any:
    """``json.loads`` with a nesting limit, a bounded integer size and no NaN/Infinity.

    Raises
    ------
    InputError (or ``error``)
        Invalid JSON, nesting deeper than ``max_depth``, an integer beyond Python's
        digit limit, or a bare NaN/Infinity constant.
    """
    depth = json_depth(text)
    if depth > max_depth:
        raise error(f"{source}: JSON nested {depth} levels deep (mrid reads at most {max_depth})")

    def refuse_constant(name: str) -> float:
        raise error(f"{source}: JSON holds {name}, which is not valid JSON (write null)")

    try:
        return json.loads(text, parse_constant=refuse_constant)
    except json.JSONDecodeError as exc:
        raise error(f"{source}: not valid JSON ({exc.msg}: line {exc.lineno} column {exc.colno})") from None
    except (ValueError, RecursionError) as exc:  # e.g. an integer of 5000 digits
        raise error(f"{source}: not usable JSON ({str(exc).splitlines()[0]})") from None


def json_depth(text: str) -> int:
    """Deepest nesting of arrays/objects in JSON text (strings skipped), without parsing it.

    One linear pass over the bytes (no regex: a backtracking string pattern needs
    memory per character, 1.7 GB for one 15 MiB string).  A quote is escaped when an
    odd run of backslashes precedes it; brackets between unescaped quotes are text.
    """
    code = np.frombuffer(text.encode("utf-8", "replace"), dtype=np.uint8)
    if code.size == 0:
        return 0
    index = np.arange(code.size, dtype=np.int64 if code.size >= 2**31 else np.int32)
    backslash = code == ord("\\")
    last_plain = np.maximum.accumulate(np.where(backslash, -1, index))  # last non-backslash at or before i
    del index
    run_before = np.empty(code.size, dtype=last_plain.dtype)  # backslashes just before i
    run_before[0] = 0
    run_before[1:] = np.arange(code.size - 1, dtype=last_plain.dtype) - last_plain[:-1]
    del last_plain, backslash
    quote = (code == ord('"')) & (run_before % 2 == 0)
    del run_before
    outside = (np.cumsum(quote, dtype=np.int32 if code.size < 2**31 else np.int64) % 2) == 0
    del quote
    step = np.zeros(code.shape, dtype=np.int8)
    step[(code == ord("[")) | (code == ord("{"))] = 1
    step[(code == ord("]")) | (code == ord("}"))] = -1
    step[~outside] = 0
    return int(np.cumsum(step, dtype=np.int32 if code.size < 2**31 else np.int64).max(initial=0))


def finite_number(value: Any, what: str, error: type[InputError] = InputError) -> float:
    """A JSON/attribute value as a finite float; booleans, strings, lists and huge ints refused."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise error(f"{what}: {_short(value)} is not a number")
    try:
        out = float(value)
    except OverflowError:
        raise error(f"{what}: {_short(value)} is too large for a float") from None
    if not math.isfinite(out):
        raise error(f"{what}: {out} is not finite")
    return out


def _short(value: Any) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def samples_in_range(name: str, values: np.ndarray, where: str,
                     error: type[InputError] = InputError, unit: str = "SI") -> None:
    """Refuse samples beyond mrid's dynamic range ``|x| <= MAX_ABS_SI`` (finite values assumed).

    Values this large (a velocity of 1e200, a torque scaled by 1e300) overflow the
    normal equations of the fit and the shoelace energy; no MR device measures them.
    """
    if values.size == 0:
        return
    peak = float(np.max(np.abs(values)))
    if peak > MAX_ABS_SI:
        i = int(np.argmax(np.abs(values) > MAX_ABS_SI))
        raise error(f"{where}: {name} = {float(values[i]):g} {unit} at sample {i} is outside mrid's "
                    f"dynamic range |{name}| <= {MAX_ABS_SI:g} {unit} (wrong units or a corrupt sample?)")


def peak_at_least(name: str, values: np.ndarray, where: str,
                  error: type[InputError] = InputError, unit: str = "SI") -> None:
    """Refuse a column whose largest |value| is below ``MIN_PEAK_SI`` (zero, or scaled by 1e-300).

    Such a column carries no loop: its energy, C_eq and fitted coefficients underflow.
    """
    peak = float(np.max(np.abs(values))) if values.size else 0.0
    if peak < MIN_PEAK_SI:
        what = "zero everywhere" if peak == 0.0 else f"at most {peak:g} {unit}"
        raise error(f"{where}: {name} is {what}, below mrid's smallest peak {MIN_PEAK_SI:g} {unit} "
                    "(an empty channel, or the wrong units?)")


def time_steps(t: np.ndarray, where: str, error: type[InputError] = InputError) -> None:
    """Refuse time steps below ``MIN_TIME_STEP`` (increasing time assumed)."""
    if t.size < 2:
        return
    dt = np.diff(t)
    if float(dt.min()) < MIN_TIME_STEP:
        i = int(np.argmax(dt < MIN_TIME_STEP)) + 1
        raise error(f"{where}: time step {float(dt[i - 1]):g} s at sample {i} is below mrid's "
                    f"smallest time step {MIN_TIME_STEP:g} s (time in the wrong unit?)")


def memory_available() -> int | None:
    """Bytes this process may still allocate, from the tightest of its address-space and
    data limits (``ulimit -v``/``-d``), the cgroup's memory limit and the machine's
    available memory; None where none of them can be read (not Linux)."""
    budgets = []
    try:
        import resource

        status = Path("/proc/self/status").read_text()
        used = {key: int(status.split(f"{key}:")[1].split()[0]) * 1024 for key in ("VmSize", "VmData")
                if f"{key}:" in status}
        for limit, key in ((resource.RLIMIT_AS, "VmSize"), (getattr(resource, "RLIMIT_DATA", None), "VmData")):
            if limit is None:
                continue
            soft = resource.getrlimit(limit)[0]
            if soft != resource.RLIM_INFINITY and key in used:
                budgets.append(soft - used[key])
    except (ImportError, OSError, ValueError, IndexError):
        pass
    try:
        cgroup = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if cgroup != "max":
            budgets.append(int(cgroup) - int(Path("/sys/fs/cgroup/memory.current").read_text()))
    except (OSError, ValueError):
        pass
    try:
        meminfo = Path("/proc/meminfo").read_text()
        budgets.append(int(meminfo.split("MemAvailable:")[1].split()[0]) * 1024)
    except (OSError, ValueError, IndexError):
        pass
    return max(0, min(budgets)) if budgets else None


def address_space_limited() -> bool:
    """True under a finite ``ulimit -v`` (RLIMIT_AS), where multi-threaded allocators that
    reserve address space per thread (Arrow's) abort instead of raising MemoryError."""
    try:
        import resource

        return resource.getrlimit(resource.RLIMIT_AS)[0] != resource.RLIM_INFINITY
    except (ImportError, OSError, ValueError):
        return False


def memory_for(need: int, where: str, what: str) -> None:
    """Refuse to start reading ``what`` of ``where`` when it needs more than :func:`memory_available`.

    Raises
    ------
    MemoryLimitError
        Exit status 1: the file is fine, this process may not hold it.
    """
    available = memory_available()
    if available is not None and need > available:
        raise MemoryLimitError(f"{where}: reading {what} needs about {need / 2**20:.0f} MiB of memory, but this "
                               f"process may use only {available / 2**20:.0f} MiB more (a memory limit, "
                               "ulimit -v, or a small machine); split the file or allow more memory")


def sample_count(samples: Any, where: str = "samples", values_per_set: int = 0,
                 error: type[InputError] = InputError) -> int:
    """``samples`` as an int in ``[0, MAX_SAMPLES]`` whose ensemble fits ``MAX_ENSEMBLE_BYTES``.

    ``values_per_set`` is how many float64 values one drawn parameter set produces
    (a prediction's samples over all records); 0 skips the memory check.
    """
    if not isinstance(samples, int | np.integer) or isinstance(samples, bool) or samples < 0:
        raise error(f"{where}: {_short(samples)} is not a whole number >= 0")
    if samples > MAX_SAMPLES:
        raise error(f"{where}: {int(samples)} parameter sets is more than the {MAX_SAMPLES} mrid draws "
                    "(see docs/limits.md)")
    need = int(samples) * int(values_per_set) * 8
    if need > MAX_ENSEMBLE_BYTES:
        raise error(f"{where}: {int(samples)} parameter sets x {int(values_per_set)} samples would hold "
                    f"{need / 2**20:.0f} MiB of predictions, more than the {MAX_ENSEMBLE_BYTES // 2**20} MiB "
                    "mrid holds (fewer sets, or fewer or shorter records)")
    return int(samples)


def random_seed(seed: Any, where: str = "seed", error: type[InputError] = InputError) -> int | None:
    """A random seed: None or a whole number >= 0 (numpy's ``default_rng`` refuses negatives)."""
    if seed is None:
        return None
    if not isinstance(seed, int | np.integer) or isinstance(seed, bool) or seed < 0:
        raise error(f"{where}: {_short(seed)} is not a whole number >= 0")
    return int(seed)


def frequency_within(frequency: float, t: np.ndarray, where: str, error: type[InputError] = InputError) -> None:
    """Refuse an excitation frequency [Hz] the record's samples cannot carry.

    Above the Nyquist frequency (half the median sampling rate) the samples cannot
    show one cycle.  Eq. 1 divides by the frequency, so 1e300 Hz made C_eq 1e-300.
    (A low frequency is not refused here: a record shorter than a cycle is refused
    where cycles are cut.)
    """
    if t.size < 2:
        return
    nyquist = 0.5 / float(np.median(np.diff(t)))
    if frequency > nyquist:
        raise error(f"{where}: frequency {frequency:g} Hz is above the record's Nyquist frequency "
                    f"{nyquist:g} Hz (half its sampling rate; wrong units?)")


def hdf5_members(group: Any, where: str, error: type[InputError] = InputError) -> list[tuple[str, Any]]:
    """The (name, object) members of an h5py group, following hard links only.

    Soft and external links are refused before they are resolved, so a link loop, a
    dangling link or a link into another file never reaches the reader.
    """
    import h5py

    out = []
    for name in group:
        link = group.get(name, getlink=True)
        if isinstance(link, h5py.ExternalLink):
            raise error(f"{where}/{name}: is an external link to {link.filename}:{link.path} "
                        "(mrid does not follow links out of the file)")
        if isinstance(link, h5py.SoftLink):
            raise error(f"{where}/{name}: is a soft link to {link.path!r} (mrid reads hard links only)")
        try:
            out.append((name, group[name]))
        except (KeyError, OSError) as exc:
            raise error(f"{where}/{name}: cannot be opened ({exc})") from None
    return out


def hdf5_declared_within(fh: Any, where: str, error: type[InputError] = InputError,
                         max_bytes: int = MAX_FILE_VALUES_BYTES) -> None:
    """Refuse an HDF5 file whose datasets together declare more than ``max_bytes`` as float64.

    Summed over every dataset reachable by hard links, from the declared shapes, before
    any data is read: three never-written chunked datasets with a fill value cost a
    61 KB file nothing, and their reader 5 GB.
    """
    import h5py

    total = [0, 0]  # values, datasets

    def add(name: str, obj: Any) -> None:
        if isinstance(obj, h5py.Dataset) and obj.dtype.kind in "iufc":
            total[0] += int(obj.size)
            total[1] += 1

    try:
        fh.visititems(add)  # hard links only: soft and external links are not followed
    except (KeyError, OSError, RuntimeError) as exc:
        raise error(f"{where}: cannot be walked ({str(exc).splitlines()[0]})") from None
    if total[0] * 8 > max_bytes:
        raise error(f"{where}: its {total[1]} datasets declare {total[0]} values ({total[0] * 8} bytes as "
                    f"float64), more than the {max_bytes} bytes mrid reads from one file (see docs/limits.md)")
    memory_for(total[0] * HDF5_BYTES_PER_VALUE, where, f"its {total[0]} values")


def hdf5_array(dataset: Any, where: str, error: type[InputError] = InputError,
               max_bytes: int = MAX_DATASET_BYTES, ndim: int | None = 1) -> np.ndarray:
    """A real numeric HDF5 dataset read as float64, after checking what the file declares.

    The declared shape and type are checked before any data is read, so a small
    compressed or sparse file declaring 1e9 values is refused without allocating them.
    """
    if dataset.dtype.kind not in "iuf":
        what = "complex" if dataset.dtype.kind == "c" else f"of type {dataset.dtype}"
        raise error(f"{where}: dataset is {what}; mrid reads real numbers")
    if ndim is not None and dataset.ndim != ndim:
        raise error(f"{where}: dataset has shape {dataset.shape}, expected {ndim}-D")
    if dataset.external or dataset.is_virtual:
        raise error(f"{where}: dataset stores its data in other files (external or virtual); "
                    "mrid reads data inside the file only")
    declared = int(dataset.size) * 8  # float64 after conversion
    if declared > max_bytes:
        raise error(f"{where}: dataset declares {int(dataset.size)} values ({declared} bytes as "
                    f"float64), more than the {max_bytes} bytes mrid reads (see docs/limits.md)")
    try:
        return np.asarray(dataset[()], dtype=float)
    except (OSError, TypeError, ValueError) as exc:
        raise error(f"{where}: cannot read ({str(exc).splitlines()[0]})") from None


def attr_text(value: Any, where: str, error: type[InputError] = InputError) -> str:
    """An HDF5 attribute as text; bytes that are not UTF-8, or longer than
    ``MAX_ATTRIBUTE_BYTES``, are an error naming the attribute."""
    size = len(value) if isinstance(value, bytes | str) else 0
    if size > MAX_ATTRIBUTE_BYTES:
        raise error(f"{where}: attribute holds {size} bytes of text, more than the {MAX_ATTRIBUTE_BYTES} "
                    "mrid reads (see docs/limits.md)")
    if isinstance(value, bytes | np.bytes_):
        try:
            return bytes(value).decode("utf-8")
        except UnicodeDecodeError:
            raise error(f"{where}: attribute is not UTF-8 text") from None
    return str(value)


#: most repeats (``*``, ``+``, ``{m,n}``) of a file-name pattern that can match one same character
MAX_OVERLAPPING_REPEATS = 3
#: most quantifiers of any kind in a file-name pattern
MAX_PATTERN_QUANTIFIERS = 16


def safe_pattern(pattern: str, where: str, error: type[InputError] = InputError) -> str:
    """Refuse a file-name regex whose backtracking can take more than polynomial time.

    Checked on the parsed pattern, by construction, before it meets any name (Python's
    ``re`` has no time limit):

    * a repeated group (``*``, ``+``, ``{m,n}`` with n > 1) may hold no quantifier, no
      alternation and no backreference: ``(a+)+``, ``((a+))+``, ``(a|a)+``, ``(a?)*``
      can match one name in exponentially many ways;
    * at most :data:`MAX_OVERLAPPING_REPEATS` repeats may match one same character
      (``.*a.*a.*a.*b`` tries n^4 splits of a name of ``a``);
    * at most :data:`MAX_PATTERN_QUANTIFIERS` quantifiers in all.
    """
    try:
        tree = _sre_parser.parse(pattern)
    except (re.error, OverflowError, RecursionError):
        return pattern  # not a regex: re.compile says why
    problem = _backtracking_problem(tree)
    if problem is not None:
        raise error(f"{where}: pattern {pattern!r} {problem}, which can take exponential time (or a very "
                    "long polynomial one) on a near-miss file name; write it without (see docs/limits.md)")
    return pattern


_REPEATS = {_sre.MAX_REPEAT, _sre.MIN_REPEAT, getattr(_sre, "POSSESSIVE_REPEAT", _sre.MAX_REPEAT)}
_CATEGORY_CLASSES = {_sre.CATEGORY_DIGIT: r"\d", _sre.CATEGORY_NOT_DIGIT: r"\D", _sre.CATEGORY_SPACE: r"\s",
                     _sre.CATEGORY_NOT_SPACE: r"\S", _sre.CATEGORY_WORD: r"\w", _sre.CATEGORY_NOT_WORD: r"\W"}
_UNIVERSE = [chr(c) for c in range(256)]


def _backtracking_problem(tree: Any) -> str | None:
    """What makes a parsed pattern backtrack badly (the phrase of the message), or None."""
    repeats: list[set[str]] = []  # characters each repeat (max > 1) can match
    quantifiers = 0
    stack = [(tree, False)]  # (subpattern, inside a repeated group)
    while stack:
        node, repeated = stack.pop()
        for op, arg in node:
            if op in _REPEATS:
                low, high, body = arg
                quantifiers += 1
                if repeated:
                    return "repeats a group that holds a quantifier (e.g. '(a+)+' or '(a?)*')"
                if high != 1:
                    repeats.append(_characters(body))
                stack.append((body, repeated or high != 1))
            elif op == _sre.BRANCH:
                if repeated:
                    return "repeats an alternation (e.g. '(a|a)+')"
                stack.extend((branch, repeated) for branch in arg[1])
            elif op in (_sre.GROUPREF, _sre.GROUPREF_EXISTS) and repeated:
                return "repeats a backreference"
            elif op == _sre.SUBPATTERN:
                stack.append((arg[-1], repeated))
            elif op in (_sre.ASSERT, _sre.ASSERT_NOT):
                stack.append((arg[1], repeated))
            elif op == getattr(_sre, "ATOMIC_GROUP", None):
                stack.append((arg, repeated))
    if quantifiers > MAX_PATTERN_QUANTIFIERS:
        return f"has {quantifiers} quantifiers (mrid takes at most {MAX_PATTERN_QUANTIFIERS})"
    universe = set(_UNIVERSE).union(*repeats) if repeats else set()
    for char in sorted(universe, key=lambda c: (not c.isalnum(), c)):  # name a letter if one
        count = sum(char in chars for chars in repeats)
        if count > MAX_OVERLAPPING_REPEATS:
            return (f"has {count} repeats that can all match {char!r} (mrid takes at most "
                    f"{MAX_OVERLAPPING_REPEATS})")
    return None


def _characters(body: Any) -> set[str]:
    """The characters (of Latin-1, and any literal named) the atoms of ``body`` can match."""
    out: set[str] = set()
    stack = [body]
    while stack:
        for op, arg in stack.pop():
            if op == _sre.LITERAL:
                out.add(chr(arg))
            elif op in (_sre.NOT_LITERAL, _sre.ANY):
                out.update(c for c in _UNIVERSE if op == _sre.ANY or c != chr(arg))
            elif op == _sre.IN:
                out.update(_class_members(arg))
            elif op in _REPEATS:
                stack.append(arg[2])
            elif op == _sre.SUBPATTERN:
                stack.append(arg[-1])
            elif op == _sre.BRANCH:
                stack.extend(arg[1])
    return out


def _class_members(items: Any) -> set[str]:
    """Members of a character class ``[...]`` among Latin-1 (and its literals)."""
    negate = any(op == _sre.NEGATE for op, _ in items)
    inside: set[str] = set()
    for op, arg in items:
        if op == _sre.LITERAL:
            inside.add(chr(arg))
        elif op == _sre.RANGE:
            inside.update(chr(c) for c in range(arg[0], min(arg[1], 255) + 1))
        elif op == _sre.CATEGORY and arg in _CATEGORY_CLASSES:
            cls = re.compile(_CATEGORY_CLASSES[arg])
            inside.update(c for c in _UNIVERSE if cls.fullmatch(c))
    return set(_UNIVERSE) - inside if negate else inside


@contextlib.contextmanager
def decoded_text(where: str, error: type[InputError] = InputError) -> Iterator[None]:
    """Turn a UnicodeDecodeError raised inside the block (names, attributes) into ``error``."""
    try:
        yield
    except UnicodeDecodeError:
        raise error(f"{where}: holds a name or text attribute that is not UTF-8") from None
