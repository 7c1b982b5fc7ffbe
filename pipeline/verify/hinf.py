"""H-infinity norm of a continuous-time state-space system, and the conserved mode.

``hinf_norm`` is SLICOT's AB13DD (Bruinsma & Steinbuch 1990 two-step
algorithm, through slycot), the fast path for studies that need thousands of
norms (issue 9: ~1 ms instead of ~33 ms per norm on the reduced Case 1 loop,
measured by ``bench/bench_synthesis.py``). ``hinf_bisection`` is our own
Hamiltonian bisection (Boyd, Balakrishnan & Kabamba 1989), kept as the
independent cross-check (tests): for Hurwitz A and D = 0,
gamma > ||C (sI - A)^{-1} B||_inf iff

    H(gamma) = [[A, B B^T / gamma^2], [-C^T C, -A^T]]

has no eigenvalue on the imaginary axis. ``control_norm`` is python-control's
``norm(sys, 'inf')`` (an independent implementation), used as a cross-check.

The composite loop of Eq. (14) is not Hurwitz: the conserved sum of tie-line
deviations gives an eigenvalue at 0 for every gain (``model.conserved_tie_mode``).
That mode is uncontrollable from d (w^T F = 0), so the transfer function d -> z_c
has no pole there and its norm is finite. ``remove_conserved`` removes it
exactly and says so: with W the left null vectors (W^T A = 0, W^T B = 0, both
verified), the orthogonal change of coordinates [V W]^T (V spanning W-perp)
makes the W-block of the state autonomous and unforced, so
G(s) = C V (sI - V^T A V)^{-1} V^T B exactly, and V^T A V carries every
eigenvalue of A but the removed zeros. Nothing is dropped silently: the
removed eigenvalues and the residuals are returned.

Units: the norm has the units of z_c per unit of d (the model's pu, Hz).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla


def _sigma_max(A, B, C, D, w: float) -> float:
    n = A.shape[0]
    G = C @ np.linalg.solve(1j * w * np.eye(n) - A, B) + D
    return float(np.linalg.norm(G, 2))


#: Relative tolerance of AB13DD's norm (its ``tol``).
SLICOT_TOL = 1e-10


def _prepare(A, B, C, D):
    A, B, C = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C))
    D = np.zeros((C.shape[0], B.shape[1])) if D is None else np.atleast_2d(np.asarray(D, dtype=float))
    eig = np.linalg.eigvals(A)
    if np.any(eig.real >= 0):
        raise ValueError(f"A is not Hurwitz (max Re = {eig.real.max():.3e}); the H-inf norm formula needs a stable A")
    return A, B, C, D, eig


#: Above this many states ``hinf_norm`` uses ``hinf_two_step`` instead of AB13DD. Measured on the
#: true loop of the N-area chain (bench/bench_scaling.py, 2 shared cores under load): at 500 states
#: AB13DD 28 s, the two-step algorithm 12 s; at 1000 states AB13DD 103 s.
LARGE_N = 400


def hinf_norm(A, B, C, D=None) -> tuple[float, float]:
    """||C (sI - A)^{-1} B + D||_inf and the frequency (rad/s) where it peaks (SLICOT AB13DD; above
    ``LARGE_N`` states with D = 0, ``hinf_two_step``).

    Requires A Hurwitz (raises ValueError otherwise: an unstable or marginal
    system has no finite norm; remove uncontrollable modes first); then the
    L-inf norm AB13DD computes is the H-inf norm. Relative accuracy
    ``SLICOT_TOL``. If slycot is missing or AB13DD reports an arithmetic
    failure, the bisection (``hinf_bisection``) answers instead.

    Parameters
    ----------
    A : array_like
        (n x n) Hurwitz state matrix (time in s).
    B : array_like
        (n x m) input matrix.
    C : array_like
        (p x n) output matrix.
    D : array_like, optional
        (p x m) feedthrough; None: zero.

    Returns
    -------
    norm : float
        ||G||_inf, in units of the output per unit of the input (z_c per pu of load for Eq. (14)).
    peak : float
        Frequency of the peak (rad/s); 0.0 when G = D.

    Raises
    ------
    ValueError
        If A is not Hurwitz.
    """
    A, B, C, D, _ = _prepare(A, B, C, D)
    if not np.any(B) or not np.any(C):
        return (float(np.linalg.norm(D, 2)) if D.size else 0.0), 0.0
    try:
        from slycot import ab13dd
        from slycot.exceptions import SlycotError
    except ImportError:
        return hinf_bisection(A, B, C, D)
    n, m, p = A.shape[0], B.shape[1], C.shape[0]
    if n > LARGE_N and not np.any(D):
        return hinf_two_step(A, B, C)
    try:
        g, w = ab13dd("C", "I", "N", "D" if np.any(D) else "Z", n, m, p, A, np.eye(n), B, C, D, tol=SLICOT_TOL)
    except SlycotError:
        return hinf_bisection(A, B, C, D)
    return float(g), float(w)


def hinf_bisection(A, B, C, D=None, rtol: float = 1e-9, max_iter: int = 200) -> tuple[float, float]:
    """The project's own Hamiltonian bisection (the cross-check of ``hinf_norm``).

    Requires A Hurwitz (ValueError otherwise) and D = 0. Lower bound from a
    log-spaced sweep and the imaginary eigenvalues of H; bisection on gamma
    until (hi - lo) <= rtol * hi.

    Parameters
    ----------
    A, B, C : array_like
        (n x n) Hurwitz, (n x m), (p x n).
    D : array_like, optional
        Must be None or zero.
    rtol : float, optional
        Relative width of the final bracket.
    max_iter : int, optional
        Largest number of bisection steps.

    Returns
    -------
    norm : float
        The bracket's upper end (an upper bound of ||G||_inf).
    peak : float
        Frequency of the largest sigma_max found (rad/s).

    Raises
    ------
    ValueError
        If A is not Hurwitz or D is not zero.
    """
    A, B, C, D, eig = _prepare(A, B, C, D)
    if np.any(D):
        raise ValueError("only D = 0 is supported (Eq. (14) is strictly proper)")
    n = A.shape[0]
    # candidate frequencies: 0, the poles' magnitudes, and a log sweep
    mags = np.abs(eig)
    ws = np.concatenate([[0.0], mags, np.logspace(np.log10(max(mags.min(), 1e-6)) - 2,
                                                  np.log10(mags.max()) + 2, 400)])
    vals = [_sigma_max(A, B, C, D, w) for w in ws]
    k = int(np.argmax(vals))
    lo, w_peak = vals[k], float(ws[k])
    if lo == 0.0:
        return 0.0, 0.0
    hi = 2.0 * lo
    BBt, CtC = B @ B.T, C.T @ C

    def imag_eigs(g):
        H = np.block([[A, BBt / g ** 2], [-CtC, -A.T]])
        ev = np.linalg.eigvals(H)
        tol = 1e-8 * max(1.0, np.abs(ev).max())
        return ev[np.abs(ev.real) < tol].imag

    while imag_eigs(hi).size:   # make sure hi is an upper bound
        lo, hi = hi, 2.0 * hi
    for _ in range(max_iter):
        if hi - lo <= rtol * hi:
            break
        g = 0.5 * (lo + hi)
        im = imag_eigs(g)
        if im.size:
            # gamma below the norm: sigma(jw) crosses g at these w; raise lo to the best of them
            cand = [_sigma_max(A, B, C, D, abs(w)) for w in im]
            j = int(np.argmax(cand))
            if cand[j] > lo:
                lo, w_peak = cand[j], float(abs(im[j]))
            lo = max(lo, g)
        else:
            hi = g
    return float(hi), w_peak


#: Relative gap of ``hinf_two_step``: the Hamiltonian test at g (1 + TWO_STEP_RTOL) proves the norm
#: below it, and g itself is a value of sigma_max(G(jw)), so the norm is known to this relative accuracy.
TWO_STEP_RTOL = 1e-7


def hinf_two_step(A, B, C, rtol: float = TWO_STEP_RTOL, max_rounds: int = 20) -> tuple[float, float]:
    """||C (sI - A)^{-1} B||_inf for a large Hurwitz A (D = 0), with numpy's dense eigensolver.

    The two-step algorithm (Boyd & Balakrishnan 1990; Bruinsma & Steinbuch 1990) with a good start:
    (1) a lower bound g = max sigma_max(G(jw)) over candidate frequencies (0, the imaginary parts
    of the poles, a log sweep), evaluated in the poles' coordinates (one eigen-decomposition), then
    refined by a bounded scalar search on the exact sigma_max (a direct solve per frequency);
    (2) the Hamiltonian H(g (1 + rtol)) of the module docstring: no eigenvalue on the imaginary axis
    proves ||G||_inf < g (1 + rtol), done; otherwise its imaginary eigenvalues are the frequencies
    where sigma_max crosses that level, and the midpoints between neighbouring ones (Bruinsma &
    Steinbuch) give a larger g: refine and repeat. The candidate grid only decides the speed, never
    the answer: the Hamiltonian test decides. Returns (g, peak frequency in rad/s): g is attained
    (sigma_max(G(j w_peak)) = g) and the norm is below g (1 + rtol).

    Parameters
    ----------
    A, B, C : array_like
        (n x n) Hurwitz, (n x m), (p x n).
    rtol : float, optional
        Relative accuracy (default ``TWO_STEP_RTOL``).
    max_rounds : int, optional
        Largest number of Hamiltonian tests.

    Returns
    -------
    norm : float
        g, with g <= ||G||_inf < g (1 + rtol).
    peak : float
        w_peak (rad/s).

    Raises
    ------
    ValueError
        If A is not Hurwitz.
    RuntimeError
        If no upper bound is certified within ``max_rounds``.
    """
    from scipy.optimize import minimize_scalar

    A, B, C, D, eig = _prepare(A, B, C, None)
    if not np.any(B) or not np.any(C):
        return 0.0, 0.0
    n = A.shape[0]
    lam, V = np.linalg.eig(A)
    Bm, Cm = np.linalg.solve(V, B), C @ V

    def modal(w):
        return float(np.linalg.norm((Cm / (1j * w - lam)) @ Bm, 2))

    def exact(w):
        return _sigma_max(A, B, C, D, w)

    def refine(ws: np.ndarray, vals: np.ndarray) -> tuple[float, float]:
        order = np.argsort(ws)
        ws, vals = ws[order], vals[order]
        k = int(np.argmax(vals))
        lo, hi = ws[max(k - 1, 0)], ws[min(k + 1, len(ws) - 1)]
        best = (exact(ws[k]), float(ws[k]))
        if hi > lo:
            r = minimize_scalar(lambda w: -exact(w), bounds=(lo, hi), method="bounded",
                                options={"xatol": 1e-10 * max(1.0, hi)})
            if -r.fun > best[0]:
                best = (float(-r.fun), float(r.x))
        return best

    mags = np.abs(lam.imag)
    slow = np.abs(lam).min()
    ws = np.unique(np.concatenate([[0.0], mags[mags > 0],
                                   np.logspace(np.log10(max(slow, 1e-6)) - 2, np.log10(np.abs(lam).max()) + 1, 120)]))
    g, w_peak = refine(ws, np.array([modal(w) for w in ws]))
    BBt, CtC = B @ B.T, C.T @ C
    for _ in range(max_rounds):
        level = g * (1 + rtol)
        ev = np.linalg.eigvals(np.block([[A, BBt / level ** 2], [-CtC, -A.T]]))
        tol = 1e-8 * max(1.0, float(np.abs(ev).max()))
        im = np.sort(np.abs(ev[np.abs(ev.real) < tol].imag))
        if im.size == 0:
            return float(g), w_peak
        cand = np.unique(np.concatenate([im, 0.5 * (im[1:] + im[:-1])]))
        g2, w2 = refine(cand, np.array([exact(w) for w in cand]))
        if g2 <= g * (1 + 0.5 * rtol):
            # sigma_max reaches no higher than g where H says it crosses: round-off at the tolerance
            return float(g), w_peak
        g, w_peak = g2, w2
    raise RuntimeError(f"hinf_two_step: no certified upper bound after {max_rounds} rounds (n = {n})")


def control_norm(A, B, C) -> float:
    """python-control's H-inf norm (independent cross-check of ``hinf_norm``).

    python-control 0.10.2's scipy path fails with a broadcast error when the
    system is not square (it builds the Hamiltonian with an identity of the
    wrong size); the system is squared up with zero input columns or zero
    output rows, which leaves the largest singular value, hence the norm, unchanged.

    Parameters
    ----------
    A, B, C : array_like
        (n x n) Hurwitz, (n x m), (p x n); D = 0.

    Returns
    -------
    float
        ||C (sI - A)^{-1} B||_inf by python-control (0.0 when B or C is zero).
    """
    import control

    A, B, C = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C))
    if not np.any(B) or not np.any(C):
        return 0.0      # G = 0; python-control would divide by its zero norm
    k = max(B.shape[1], C.shape[0])
    Bs = np.hstack([B, np.zeros((B.shape[0], k - B.shape[1]))])
    Cs = np.vstack([C, np.zeros((k - C.shape[0], C.shape[1]))])
    return float(control.norm(control.ss(A, Bs, Cs, np.zeros((k, k))), "inf", method="scipy"))


@dataclass(frozen=True)
class Reduced:
    """A system with its conserved (uncontrollable) modes removed, and the evidence.

    Parameters
    ----------
    A, B, C : numpy.ndarray
        Reduced V^T A V ((n - k) x (n - k)), V^T B ((n - k) x m), C V (p x (n - k)).
    removed_eigs : numpy.ndarray
        (k,) eigenvalues of A not in the reduced A (should be ~0).
    residual_WA, residual_WB : float
        ||W^T A||_F and ||W^T B||_F.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    removed_eigs: np.ndarray     # eigenvalues of A not in the reduced A (should be ~0)
    residual_WA: float           # ||W^T A||
    residual_WB: float           # ||W^T B||


def remove_conserved(A, B, C, W, tol: float = 1e-9) -> Reduced:
    """Remove the left-invariant, unforced subspace span(W) exactly (see the module docstring).

    W (n x k, orthonormal columns) must satisfy W^T A = 0 and W^T B = 0 to
    ``tol`` relative to ||A||, ||B||; otherwise ValueError (removing it would
    change the transfer function).

    Parameters
    ----------
    A : numpy.ndarray
        (n x n) state matrix (e.g. A_cl of Eq. (14)).
    B : numpy.ndarray
        (n x m) input matrix.
    C : numpy.ndarray
        (p x n) output matrix.
    W : array_like
        (n x k) left null vectors (re-orthonormalised here).
    tol : float, optional
        Relative tolerance of W^T A = 0, W^T B = 0.

    Returns
    -------
    Reduced
        The reduced system and the evidence (removed eigenvalues, residuals).

    Raises
    ------
    ValueError
        If span(W) is not left-invariant and unforced to ``tol``.
    """
    W = np.linalg.qr(np.asarray(W, dtype=float))[0]
    rA = float(np.linalg.norm(W.T @ A))
    rB = float(np.linalg.norm(W.T @ B))
    if rA > tol * max(1.0, np.linalg.norm(A)) or rB > tol * max(1.0, np.linalg.norm(B)):
        raise ValueError(f"span(W) is not left-invariant and unforced: ||W^T A|| = {rA:.2e}, ||W^T B|| = {rB:.2e}")
    V = sla.null_space(W.T)
    Ar = V.T @ A @ V
    full = np.sort_complex(np.linalg.eigvals(A))
    red = np.linalg.eigvals(Ar)
    # removed eigenvalues: match each reduced one to its nearest full one and take the leftovers
    # (vectorised: the Python loop over a list cost 3 s at 1000 states)
    used = np.zeros(full.shape, dtype=bool)
    for lam in red:
        d = np.abs(full - lam)
        d[used] = np.inf
        used[int(np.argmin(d))] = True
    return Reduced(A=Ar, B=V.T @ B, C=C @ V, removed_eigs=full[~used], residual_WA=rA, residual_WB=rB)
