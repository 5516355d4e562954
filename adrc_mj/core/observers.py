"""Extended state observers in the error domain: one linear core for all six of the paper's observers.

Every observer here is linear in the error domain,

    x_hat' = F x_hat + G [y, u]^T,      [e_hat, e_dot_hat, f_hat]^T = C x_hat,

with ``y`` the measured control error ``e = q_d - q`` (plus noise) and ``u = (tau - h_m_hat) / J_hat`` the scaled
control signal, so that the error dynamics of eq. (2) read ``e'' = f - u``. An observer is built from

* a *structure*: the extended-state model ``z' = A z + b u`` (``eso`` of order n, eqs. 4/6 and 8/9; ``reso``,
  eq. 6-7, with the harmonic-oscillator row ``f''' = -omega_r^2 f'``), and
* an *architecture*: ``luenberger`` (high-gain, binomial gains, eqs. 4, 7, 9) or ``am`` (Astolfi/Marconi, eq. 10:
  n-1 cascaded blocks of two states with gains ``omega_o kappa_i1`` and ``omega_o^2 kappa_i2``).

Names: ``eso<n>`` / ``am-eso<n>`` for 2 <= n <= 20, ``reso`` / ``am-reso`` (n = 5). High orders are refused where
their repeated poles cannot be placed in double precision (see ``POLE_TOLERANCE``).

Departures from the printed paper (each checked in ``tests/test_observers.py``):

* Eqs. (4) and (7) print the innovation as ``l (y_hat - y)``, which makes ``A + l c`` unstable. We use
  ``l (y - y_hat)`` as eq. (9) does.
* The printed last AM gain for n = 5 is 0.025; the authors' code and the paper's tables use 0.0225, the value of
  the closed form in :func:`am_kappa` (all 2(n-1) AM poles at ``-lam omega_o``).
* In AM RESO the resonant term ``-omega_r^2 z4`` of the last block uses that block's own estimate of z4
  (``xi_41``), not ``xi_32`` as the paper's map L would give. In general each block uses its own estimates of
  the two states it carries, and ``z_hat = L xi`` for every other state.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import expm

from adrc_mj.core.validation import check, check_number

OBSERVERS = ("eso3", "eso5", "reso", "am-eso3", "am-eso5", "am-reso")
_NAME = re.compile(r"^(?P<am>am-)?(?:(?P<reso>reso)|eso(?P<n>\d+))$")
RESO_ORDER = 5
# A pole of multiplicity m moves by about eps^(1/m) of its size when its matrix is rounded to double precision:
# the realised poles of eso<n> (multiplicity n) and am-eso<n> (2(n-1)) drift from their design as n grows.
# They must stay within POLE_TOLERANCE (relative) of it: ESO n <= 11 and AM n <= 6 do at every omega_o in
# 1e-3..1e8, ESO n = 12, 13 and AM n = 7 at some, ESO n >= 14 and AM n >= 8 at none.
POLE_TOLERANCE = 0.1
# Far beyond those orders a name is refused before its matrices are built (eso100000 would need 80 GB).
MAX_ORDER = 20
#: the highest bandwidth (rad/s) of any observer: the poles are placed within POLE_TOLERANCE up to 1e8, and
#: omega_o^n overflows double precision long before 1e300
OMEGA_MAX = 1e8


def check_omega(value, name: str = "omega_o") -> float:
    """An observer bandwidth (rad/s): a finite number in (0, :data:`OMEGA_MAX`], or ValueError naming it."""
    return check_number(name, value, 0, OMEGA_MAX, strict=True)


def error_model(n: int, omega_r: float | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Extended-state model ``z' = A z + b u``, ``y = c z`` of eq. (4) (n = 3), (8) (n = 5) or (6) (RESO).

    The state is ``[e, e', f, f', ...]`` (ESO) or ``[e, e', f, f_o', f_o'']`` (RESO, ``omega_r`` given).
    ``b = -e_2`` because ``e'' = f - u``.
    """
    A = np.eye(n, k=1)  # A_n of eq. (4)
    if omega_r is not None:
        A[4, 3] = -omega_r**2  # harmonic oscillator f_o'' + omega_r^2 f_o = 0, eq. (5)-(6)
    b = np.zeros(n)
    b[1] = -1.0
    c = np.zeros(n)
    c[0] = 1.0
    return A, b, c


def luenberger_gains(n: int, omega_o: float) -> np.ndarray:
    """Binomial gains ``l_i = C(n, i) omega_o^i``: all poles of ``A_n - l c`` at ``-omega_o`` (eqs. 4, 7, 9)."""
    return np.array([math.comb(n, i) * omega_o**i for i in range(1, n + 1)])


def am_kappa(n: int, lam: float = 0.3, N: int | None = None) -> np.ndarray:
    """AM design parameters ``kappa_i = [2 lam, lam^2 (N - i) / i]``, i = 1..n-1, as an (n-1, 2) array.

    With ``N = n`` the AM chain's 2(n-1) poles all sit at ``-lam omega_o``. The paper's sets are this form:
    n = 5 with ``lam = 0.3, N = 5`` (last gain 0.0225, printed 0.025) and n = 3 with ``lam = 0.4, N = 4``.
    """
    if n < 2:
        raise ValueError(f"AM observer order n={n} is not allowed: n >= 2")
    N = n if N is None else N
    if not (lam > 0 and N >= n):
        raise ValueError(f"am_kappa needs lam > 0 and N >= n; got lam={lam}, N={N}, n={n}")
    i = np.arange(1, n)
    return np.column_stack([np.full(n - 1, 2 * lam), lam**2 * (N - i) / i])


def paper_kappa(n: int) -> np.ndarray:
    """The kappa the paper uses for AM ESO n = 3 and n = 5 / AM RESO; the ``N = n`` form for other orders."""
    return am_kappa(3, lam=0.4, N=4) if n == 3 else am_kappa(n, lam=0.3)


def _am_matrices(A: np.ndarray, b: np.ndarray, kappa: np.ndarray, omega_o: float):
    """F, G, C of the AM observer (eq. 10) for the structure ``z' = A z + b u``."""
    n = A.shape[0]
    m = 2 * (n - 1)
    L = np.zeros((n, m))  # z_hat = L xi, L = blkdiag(I_2, b_2, ..., b_2)
    L[0, 0] = L[1, 1] = 1.0
    for j in range(2, n):
        L[j, 2 * (j - 1) + 1] = 1.0
    F = np.zeros((m, m))
    G = np.zeros((m, 2))
    for i in range(n - 1):
        S = L.copy()  # block i carries z_i, z_{i+1}: it uses its own estimates of them
        S[i], S[i + 1] = 0.0, 0.0
        S[i, 2 * i] = S[i + 1, 2 * i + 1] = 1.0
        eps = np.zeros(m + 1)  # [xi, y] -> eps_i
        eps[2 * i] = -1.0
        if i == 0:
            eps[m] = 1.0  # eps_1 = y - xi_11
        else:
            eps[2 * (i - 1) + 1] = 1.0  # eps_i = xi_{i-1,2} - xi_i1
        for r, (row, gain) in enumerate(((i, omega_o * kappa[i, 0]), (i + 1, omega_o**2 * kappa[i, 1]))):
            F[2 * i + r] = A[row] @ S + gain * eps[:m]
            G[2 * i + r] = gain * eps[m], b[row]
    return F, G, L


@dataclass(frozen=True)
class ObserverParams:
    """Parameters shared by the observers of a scenario (``omega_o`` is chosen per observer)."""

    omega_r: float = 15.0

    def __post_init__(self):
        check(self, "omega_r", 0, strict=True)


class Unstable(ValueError):
    """An unstable parameter set: an observer or closed loop with an eigenvalue outside the stable region."""


def _hurwitz_or_raise(M: np.ndarray, what: str) -> np.ndarray:
    poles = np.linalg.eigvals(M)
    if not np.all(poles.real < 0):
        worst = poles[np.argmax(poles.real)]
        raise Unstable(f"{what} is not Hurwitz (unstable parameter set): eigenvalue {worst:.4g}")
    return poles


def _repeated_pole(kappa: np.ndarray) -> float | None:
    """``-lam`` if ``kappa`` is :func:`am_kappa`'s closed form with ``N = n`` (all poles at ``-lam omega_o``),
    else None (the poles of another kappa are known only from the matrix itself)."""
    lam = kappa[0, 0] / 2
    if lam > 0 and np.allclose(kappa, am_kappa(kappa.shape[0] + 1, lam), rtol=1e-12, atol=0):
        return -lam
    return None


def _check_placed(F: np.ndarray, pole: float, what: str) -> None:
    """ValueError unless every eigenvalue of ``F`` is within POLE_TOLERANCE of the designed repeated ``pole``."""
    poles = np.linalg.eigvals(F)
    off = np.abs(poles - pole).max() / abs(pole)
    if off > POLE_TOLERANCE:
        raise ValueError(f"{what} cannot be represented in double precision: its {len(poles)} poles, all designed "
                         f"at {pole:.4g}, come out between {poles.real.min():.4g} and {poles.real.max():.4g} "
                         f"(up to {100 * off:.0f} % off, allowed {100 * POLE_TOLERANCE:g} %): a pole of "
                         f"multiplicity {len(poles)} is that sensitive to rounding; use a lower order")


def check_am_kappa(kappa, n: int | None = None) -> np.ndarray:
    """Return kappa as an (n-1, 2) array if the AM chain's error dynamics are Hurwitz (and, for the closed form
    of :func:`am_kappa`, have their poles where it puts them), else raise ValueError."""
    kappa = np.asarray(kappa, dtype=float)
    if kappa.ndim != 2 or kappa.shape[1] != 2 or (n is not None and kappa.shape[0] != n - 1):
        want = f"({n - 1}, 2)" if n is not None else "(n-1, 2)"
        raise ValueError(f"kappa must have shape {want}; got shape {kappa.shape}")
    if not 2 <= kappa.shape[0] + 1 <= MAX_ORDER:
        raise ValueError(f"kappa with {kappa.shape[0]} rows (order n={kappa.shape[0] + 1}) is not allowed: "
                         f"2 <= n <= {MAX_ORDER}")
    A, b, _ = error_model(kappa.shape[0] + 1)
    F, _, _ = _am_matrices(A, b, kappa, 1.0)
    pole = _repeated_pole(kappa)
    if pole is not None:  # checked first: a drifted repeated pole can look unstable
        _check_placed(F, pole, f"the AM chain with kappa = am_kappa({kappa.shape[0] + 1}, lam={-pole:g})")
    _hurwitz_or_raise(F, f"AM error dynamics with kappa={kappa.tolist()}")
    return kappa


@dataclass(frozen=True)
class DiscreteObserver:
    """Exact ZOH discretisation of an observer at sample period Ts: ``x+ = Ad x + Bd [y, u]`` (predictive form:
    the estimate ``C x_k`` used at sample k has seen the measurements up to k-1)."""

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    Ts: float

    def step(self, x: np.ndarray, y: float, u: float) -> np.ndarray:
        return self.Ad @ x + self.Bd @ np.array([y, u])


@dataclass(frozen=True)
class Observer:
    """A linear ESO: ``x' = F x + G [y, u]``, output ``C x = [e_hat, e_dot_hat, f_hat]``."""

    name: str
    order: int
    omega_o: float
    F: np.ndarray
    G: np.ndarray
    C: np.ndarray
    omega_r: float | None = None
    kappa: np.ndarray | None = field(default=None, repr=False)

    @property
    def size(self) -> int:
        return self.F.shape[0]

    @property
    def poles(self) -> np.ndarray:
        return np.linalg.eigvals(self.F)

    def derivative(self, x: np.ndarray, y: float, u: float) -> np.ndarray:
        return self.F @ x + self.G @ np.array([y, u])

    def discretise(self, Ts: float) -> DiscreteObserver:
        """Exact ZOH discretisation (expm of the augmented matrix) for ``y`` and ``u`` held over ``Ts``."""
        if not (Ts > 0 and math.isfinite(Ts)):
            raise ValueError(f"sample period Ts={Ts} is not allowed: Ts > 0")
        m = self.size
        M = np.zeros((m + 2, m + 2))
        M[:m, :m], M[:m, m:] = self.F, self.G
        E = expm(M * Ts)
        return DiscreteObserver(E[:m, :m], E[:m, m:], self.C, Ts)


def parse_name(name: str) -> tuple[bool, bool, int]:
    """``(am, resonant, order)`` of an observer name; ValueError naming the known ones otherwise."""
    match = _NAME.match(name) if isinstance(name, str) else None
    if match is None:
        raise ValueError(f"unknown observer {name!r}; known: {', '.join(OBSERVERS)} (or [am-]eso<n>, 2 <= n <= {MAX_ORDER})")
    resonant = match["reso"] is not None
    n = RESO_ORDER if resonant else int(match["n"])
    if not 2 <= n <= MAX_ORDER:
        raise ValueError(f"observer order n={n} in {name!r} is not allowed: 2 <= n <= {MAX_ORDER} (the poles of "
                         f"higher orders cannot be placed in double precision)")
    return match["am"] is not None, resonant, n


def make_observer(name: str, omega_o: float, omega_r: float | None = None, kappa=None) -> Observer:
    """Build an observer by name (``eso3``, ``eso5``, ``reso``, ``am-eso3``, ``am-eso5``, ``am-reso``,
    or ``[am-]eso<n>`` for 2 <= n <= 20). ``omega_r`` is required by the resonant structures; ``kappa``
    overrides the AM design parameters (default :func:`paper_kappa`)."""
    am, resonant, n = parse_name(name)
    omega_o = check_omega(omega_o, "observer bandwidth omega_o")
    if resonant:
        if omega_r is None:
            raise ValueError(f"{name} needs a resonant frequency omega_r > 0; got omega_r=None")
        omega_r = check_number(f"{name}'s resonant frequency omega_r", omega_r, 0, strict=True)
    else:
        omega_r = None
    A, b, c = error_model(n, omega_r)
    if am:
        kappa = check_am_kappa(paper_kappa(n) if kappa is None else kappa, n)
        F, G, L = _am_matrices(A, b, kappa, omega_o)
        C = L[:3]
    else:
        if kappa is not None:
            raise ValueError(f"kappa is an Astolfi/Marconi parameter; {name} is a Luenberger observer")
        l = luenberger_gains(n, omega_o)
        F = A - np.outer(l, c)  # eq. (4) with the stable innovation l (y - y_hat)
        G = np.column_stack([l, b])
        C = np.eye(n)[:3]
    if C.shape[0] < 3:  # n = 2 estimates no disturbance: f_hat = 0
        C = np.vstack([C, np.zeros((3 - C.shape[0], C.shape[1]))])
    pole = None if resonant else -1.0 if not am else _repeated_pole(kappa)
    if pole is not None:  # a design with all poles at one place: are they there?
        _check_placed(F, pole * omega_o, f"observer {name} at omega_o={omega_o:g}")
    _hurwitz_or_raise(F, f"observer {name} with omega_o={omega_o}, omega_r={omega_r}")
    return Observer(name, n, float(omega_o), F, G, C, omega_r, kappa)
