"""Certify an ICA point: the regions' left halves by Lyapunov equations, then the numpy re-check (``ica``)."""
from __future__ import annotations

import numpy as np

from .dissipative import Certificate, certified, global_controller_reduced, recheck_certificate, true_loop_reduced
from .ica_problem import Point, Problem
from .ica_start import lyap


def cert_of(pt: Point, gamma: float) -> Certificate:
    return Certificate(K=tuple(pt.K), L1=tuple(pt.L1), P=tuple(pt.P), c=pt.c, beta=pt.beta, gamma=gamma,
                       O=None if pt.O is None else tuple(pt.O), U=None if pt.U is None else tuple(pt.U),
                       R=pt.R, S=pt.S, Y=None if pt.Y is None else tuple(pt.Y),
                       Yl=None if pt.Yl is None else tuple(pt.Yl), X=pt.X, Xl=pt.Xl)


def left_halves(pb: Problem, pt: Point) -> None:
    """The left halves of the strips (Re > a) for the point's own gains, by Lyapunov equations: with
    M = A - a I anti-stable, S solving M^T S + S M = I is positive definite and -He(S A) + 2 a S = -I,
    an exact certificate of that half (``dissipative.strip_pencils`` re-checks it), with the shift of
    ``_left_lyap``; when an eigenvalue lies left of a the re-check fails. Why not in the synthesis step: the rule lowers
    the gains, which moves eigenvalues right, and the two left halves (Case 2: a = -30, -40, the
    eigenvalues at -14 to -17) cost a third of a step's solve (measured: 1.76 -> 1.21 s)."""
    if pb.control is not None and pb.control[0] is not None:
        A_r = global_controller_reduced(pb.plant, pt.K, pb.V)
        pt.S = _left_lyap(A_r, pb.control[0])
    if pb.observer is not None and pb.observer[0] is not None:
        pt.U = [_left_lyap(ad.Psi @ ad.A - pt.L1[i] @ ad.C, pb.observer[0]) for i, ad in enumerate(pb.areas)]
    if pb.area_control is not None and pb.area_control[0] is not None:
        pt.Yl = [_left_lyap(ad.A - ad.B @ np.atleast_2d(pt.K[i]), pb.area_control[0]) for i, ad in enumerate(pb.areas)]
    if pb.loop is not None and pb.loop[0] is not None:
        pt.Xl = _left_lyap(true_loop_reduced(pb.plant, pb.areas, pt.K, pt.L1, pb.V), pb.loop[0])


def _left_lyap(A: np.ndarray, a: float) -> np.ndarray:
    """``ica_start.lyap``'s left half: with lo = min Re lambda(A) > a and s = (lo + a) / 2, S solving
    (A - sI)^T S + S (A - sI) = I gives -He(S A) + 2 a S = -I - 2 (s - a) S <= -(lo - a) S."""
    return lyap(A, False, a)


def check(pb: Problem, pt: Point, gamma: float) -> tuple[bool, str, dict]:
    """Every region's matrices the point lacks (``left_halves``; the true loop's right half by a Lyapunov
    equation when the step that made the point had no loop LMI, ``ica.loop_step``), then the re-check."""
    left_halves(pb, pt)
    if pb.loop is not None and pt.X is None:
        pt.X = lyap(true_loop_reduced(pb.plant, pb.areas, pt.K, pt.L1, pb.V), True, pb.loop[1])
    checks = recheck_certificate(pb.areas, cert_of(pt, gamma), pb.plant, pb.V, pb.control, pb.observer,
                                 pb.area_control, pb.loop)
    ok, why = certified(checks, pb.delta)
    return ok, why, checks
