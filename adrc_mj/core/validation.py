"""Checks shared by every module: a bad value raises ValueError naming it and what is allowed.

* :func:`check` validates a number field of a parameter dataclass (from ``__post_init__``), :func:`check_number`
  any number argument, :func:`check_seed` / :func:`check_seeds` noise seeds.
* :func:`check_budget` and :func:`check_time` refuse, before it starts, a request whose estimated memory or
  run time is beyond a limit (the battery's ``T=1e9``, ``dt=1e-12`` and ``--seeds 100000`` ran into the OOM
  killer). The limits are overridable by environment variable: ``ADRC_MJ_MAX_MEMORY`` (bytes, or with a K, M,
  G or T suffix; default 4G), ``ADRC_MJ_MAX_SECONDS`` (default 3600) and ``ADRC_MJ_MAX_SEEDS`` (default 1000).
"""
from __future__ import annotations

import itertools
import math
import numbers
import os

MEMORY_ENV, TIME_ENV, SEEDS_ENV = "ADRC_MJ_MAX_MEMORY", "ADRC_MJ_MAX_SECONDS", "ADRC_MJ_MAX_SEEDS"
DEFAULT_MEMORY = 4 * 2**30  # bytes: a fixed default, so that what is refused does not depend on the machine
DEFAULT_SECONDS = 3600.0
DEFAULT_SEEDS = 1000  # seeds of one simulate() call: all their signals are held in memory at once
_UNITS = {"": 1, "K": 2**10, "M": 2**20, "G": 2**30, "T": 2**40}


def check_number(name: str, value, low: float = -math.inf, high: float = math.inf, *, strict: bool = False,
                 allow_inf: bool = False, integer: bool = False):
    """``value`` as a float (an int with ``integer``), or ValueError ``"<name>=<value> is not allowed: ..."``.

    It must be a real number, not a bool (``True`` would silently read as 1) and not a string, finite
    (``allow_inf``: +inf also passes, meaning "off"), ``>= low`` (``> low`` if ``strict``) and ``<= high``;
    with ``integer`` its value must be whole (``5.0`` passes as 5).
    """
    bound = f"> {_num(low)}" if strict else (f">= {_num(low)}" if low > -math.inf else "")
    if high < math.inf:
        bound += (" and " if bound else "") + f"<= {_num(high)}"
    want = ("an integer" if integer else "a finite number" + (" (or inf: off)" if allow_inf else "")) + \
        (f" {bound}" if bound else "")
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        kind = "a bool" if isinstance(value, bool) else f"a {type(value).__name__}"
        raise ValueError(f"{name}={value!r} is not allowed: it must be {want}, not {kind}")
    number = float(value)
    finite = math.isfinite(number) or (allow_inf and number == math.inf)
    in_range = (number > low if strict else number >= low) and number <= high
    if not (finite and in_range) or (integer and not number.is_integer()):
        raise ValueError(f"{name}={value!r} is not allowed: it must be {want}")
    return int(number) if integer else number


def _num(x: float) -> str:
    """A bound as a reader wants it: 1048576 as 1,048,576, 0.01 as 0.01."""
    return f"{int(x):,}" if float(x).is_integer() and 1e4 <= abs(x) < 1e15 else f"{x:g}"


def check(obj, name: str, low: float = -math.inf, high: float = math.inf, *, strict: bool = False,
          allow_inf: bool = False, integer: bool = False):
    """Validate the number ``obj.<name>`` as :func:`check_number` does (numeric strings also pass: they come
    from the command line) and store it back as a float (int with ``integer``). Works on frozen dataclasses,
    from ``__post_init__``."""
    value = getattr(obj, name)
    label = f"{type(obj).__name__}.{name}"
    if isinstance(value, str):
        try:
            value = float(value)
        except ValueError:
            raise ValueError(f"{label}={value!r} is not allowed: it must be a number") from None
    object.__setattr__(obj, name, check_number(label, value, low, high, strict=strict, allow_inf=allow_inf,
                                               integer=integer))


def check_seed(value, name: str = "seed") -> int:
    """A noise seed: an integer >= 0 (numpy's generators take no negative seeds). A float, even ``1.0``, a bool
    or None is refused: ``int(1.5)`` would silently run seed 1."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise ValueError(f"{name}={value!r} is not allowed: it must be an integer >= 0, not a "
                         f"{'bool' if isinstance(value, bool) else type(value).__name__}")
    if value < 0:
        raise ValueError(f"{name}={value!r} is not allowed: it must be an integer >= 0")
    return int(value)


def check_seeds(values, name: str = "seeds", limit: int | None = None) -> tuple[int, ...]:
    """A non-empty sequence of seeds (each as :func:`check_seed`), at most ``limit`` of them (default
    ``ADRC_MJ_MAX_SEEDS``, 1000). The count is checked before the sequence is read: ``range(10**12)`` fails
    at once instead of filling the memory."""
    limit = _env_limit(SEEDS_ENV, DEFAULT_SEEDS, int) if limit is None else limit
    if isinstance(values, (str, bytes)) or not hasattr(values, "__iter__"):
        raise ValueError(f"{name}={values!r} is not allowed: it must be a sequence of integer seeds, "
                         f"e.g. range(5)")
    sized = hasattr(values, "__len__")
    if not sized:  # an iterator: read one more than allowed, no further
        values = list(itertools.islice(values, limit + 1))
    count = len(values)
    if count > limit:
        raise ValueError(f"{name}: {count:,}{'' if sized else ' or more'} seeds are not allowed: at most "
                         f"{limit:,} in one run, whose signals are all held in memory; set {SEEDS_ENV} to allow "
                         f"more, or run them as a sweep (adrc-mj sweep), which writes each run as it finishes")
    seeds = tuple(check_seed(s, f"{name}[{i}]") for i, s in enumerate(values))
    if not seeds:
        raise ValueError(f"{name} is empty: give at least one seed")
    return seeds


def check_budget(what: str, n_samples: int, bytes_per_sample: float, limit: float | None = None) -> float:
    """Refuse a request whose memory, ``n_samples * bytes_per_sample`` bytes, is above ``limit`` (default
    ``ADRC_MJ_MAX_MEMORY``, 4 GiB). ``what`` names the request and its values, e.g. ``"T=1e9, dt=0.001 (1e12
    output samples)"``. Returns the estimate in bytes; raises ValueError naming ``what``, the estimate and
    the limit."""
    limit = _env_limit(MEMORY_ENV, DEFAULT_MEMORY, _parse_bytes) if limit is None else limit
    estimate = float(n_samples) * float(bytes_per_sample)
    if estimate > limit:
        raise ValueError(f"{what} is not allowed: it needs about {_bytes(estimate)} of memory ({n_samples:,} x "
                         f"{bytes_per_sample:g} bytes), more than the limit of {_bytes(limit)}; set {MEMORY_ENV} "
                         f"(bytes, or e.g. 16G) to allow more")
    return estimate


def check_time(what: str, n_steps: int, seconds_per_step: float, limit: float | None = None) -> float:
    """Refuse a request whose run time, ``n_steps * seconds_per_step``, is above ``limit`` seconds (default
    ``ADRC_MJ_MAX_SECONDS``, 3600). ``seconds_per_step`` should be a lower bound (the fastest machine's), so
    that only requests that are surely too long are refused. Returns the estimate; raises ValueError naming
    ``what``, the estimate and the limit."""
    limit = _env_limit(TIME_ENV, DEFAULT_SECONDS, float) if limit is None else limit
    estimate = float(n_steps) * float(seconds_per_step)
    if estimate > limit:
        raise ValueError(f"{what} is not allowed: it would take at least about {_duration(estimate)} "
                         f"({n_steps:,} steps x {seconds_per_step:.3g} s), more than the limit of "
                         f"{_duration(limit)}; set {TIME_ENV} (seconds) to allow more")
    return estimate


def _env_limit(var: str, default, parse):
    text = os.environ.get(var, "").strip()
    if not text:
        return default
    try:
        value = parse(text)
    except ValueError:
        value = None
    if value is None or not value > 0:
        raise ValueError(f"{var}={text!r} is not allowed: it must be a number > 0")
    return value


def _parse_bytes(text: str) -> float:
    unit = text[-1].upper() if text[-1].isalpha() else ""
    if unit not in _UNITS:
        raise ValueError(text)
    return float(text[:-1] if unit else text) * _UNITS[unit]


def _bytes(n: float) -> str:
    for unit in ("T", "G", "M", "K"):
        if n >= _UNITS[unit]:
            return f"{n / _UNITS[unit]:.3g} {unit}iB"
    return f"{n:.0f} bytes"


def _duration(s: float) -> str:
    for unit, size in (("years", 365.25 * 86400), ("days", 86400), ("h", 3600), ("min", 60)):
        if s >= size:
            return f"{s / size:.3g} {unit}"
    return f"{s:.3g} s"
