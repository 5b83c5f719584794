"""The result of following one damped mode ω_n(ξ): its branches and Eq. 7 near ξ_nc.

Johnson, Hu & Makse, Phys. Rev. E 91, 062208 (2015), Sec. II B: the underdamped
root ω⁺(ξ) from ω_n0 to the branch point −iλ_n at ξ_nc, where Eq. 7,
ω± = −iλ_n ± g_n (ξ_nc − ξ)^{1/2}, holds, and the two overdamped roots on the
negative imaginary axis beyond it. :mod:`simulate.spectrum.trajectories` computes
them; the conventions (e^{-iωt}, ξ in s) are those of docs/conventions.md.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["Branch", "Trajectory", "empty_branch", "eq7_roots"]


@dataclass(frozen=True)
class Branch:
    """One sampled branch of a trajectory.

    Attributes
    ----------
    xi : ndarray of float, shape (k,)
        Damping parameter ξ in s, ascending.
    omega : ndarray of complex, shape (k,)
        The root ω(ξ) in rad/s, convention e^{-iωt}.
    """

    xi: np.ndarray
    omega: np.ndarray

    def __len__(self) -> int:
        return int(self.xi.size)


def empty_branch() -> Branch:
    """A branch with no samples (a part of the trajectory not followed)."""
    return Branch(np.zeros(0), np.zeros(0, complex))


@dataclass(frozen=True)
class Trajectory:
    """The trajectory of one undamped mode as ξ grows (Fig. 1's dashed lines).

    Attributes
    ----------
    omega0 : float
        Undamped frequency ω_n0 in rad/s.
    mode : int or None
        Index of the mode in the ascending undamped spectrum, if known.
    under : Branch
        The underdamped root ω⁺ (4th quadrant) from ξ = 0 up to just below
        ξ_nc (or up to ``xi_max``). Its partner is ω⁻ = −(ω⁺)*.
    over_plus : Branch
        The overdamped root ω⁺ = −iμ, μ < λ_n, from ξ_nc to ``xi_max``.
    over_minus : Branch
        The overdamped root ω⁻ = −iμ, μ > λ_n, from ξ_nc to ``xi_max``.
    xi_nc : float
        Critical damping ξ_nc in s (NaN if not reached below ``xi_max``).
    lambda_n : float
        λ_n of Eq. 7 in rad/s: the roots coalesce at −iλ_n (NaN if not reached).
    g_n : float
        g_n of Eq. 7 in rad s^{-3/2}, from the curvature of ξ(μ) at λ_n.
    xi_max : float
        Last ξ followed, in s.
    notes : tuple of str
        Anything unusual met on the way (re-entrance into the complex plane,
        steps that hit their lower bound).
    """

    omega0: float
    mode: int | None
    under: Branch
    over_plus: Branch
    over_minus: Branch
    xi_nc: float
    lambda_n: float
    g_n: float
    xi_max: float
    notes: tuple[str, ...] = field(default=())

    @property
    def critical(self) -> bool:
        """True if the mode reached critical damping below ``xi_max``."""
        return bool(np.isfinite(self.xi_nc))

    def path(self, mirror: bool = False) -> np.ndarray:
        """The trajectory as one polyline in the complex plane, for plots.

        Parameters
        ----------
        mirror : bool
            If True, the underdamped part is the 3rd-quadrant mirror −ω*.

        Returns
        -------
        ndarray of complex
            In rad/s: ω⁺ from ω_n0 to −iλ_n, then down the axis along ω⁺'s
            overdamped branch and back up (retracing it) along ω⁻'s. See
            :meth:`segments` for the pieces without retracing.
        """
        segs = self.segments(mirror=mirror)
        if len(segs) == 1:
            return segs[0]
        return np.concatenate([segs[0], segs[1][1:], segs[1][::-1][1:], segs[2][1:]])

    def segments(self, mirror: bool = False) -> list[np.ndarray]:
        """The trajectory as polylines in the complex plane, for plots.

        Parameters
        ----------
        mirror : bool
            If True, the underdamped part is the 3rd-quadrant mirror −ω*.

        Returns
        -------
        list of ndarray of complex
            In rad/s: the underdamped root from ω_n0 (or −ω_n0) to −iλ_n, then, if
            the mode reached critical damping, the overdamped roots ω⁺ and ω⁻, each
            from −iλ_n on.
        """
        under = -np.conj(self.under.omega) if mirror else self.under.omega
        if not self.critical:
            return [under.copy()]
        nc = np.array([-1j * self.lambda_n])
        return [np.concatenate([under, nc]), np.concatenate([nc, self.over_plus.omega]),
                np.concatenate([nc, self.over_minus.omega])]

    def eq7(self, xi: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """The leading-order roots of Eq. 7 with this trajectory's λ_n, g_n, ξ_nc.

        Parameters
        ----------
        xi : float or array of float
            Damping parameter in s.

        Returns
        -------
        (ndarray, ndarray) of complex
            ω⁺ and ω⁻ in rad/s, see :func:`eq7_roots`.
        """
        return eq7_roots(xi, self.xi_nc, self.lambda_n, self.g_n)


def eq7_roots(xi: np.ndarray | float, xi_nc: float, lambda_n: float,
              g_n: float) -> tuple[np.ndarray, np.ndarray]:
    """Eq. 7 without its O(ξ − ξ_nc) term: ω± = −iλ_n ± g_n (ξ_nc − ξ)^{1/2}.

    Parameters
    ----------
    xi : float or array of float
        Damping parameter in s.
    xi_nc : float
        Critical damping in s.
    lambda_n : float
        Coalescence point −iλ_n, λ_n in rad/s.
    g_n : float
        Branch-point coefficient in rad s^{-3/2}.

    Returns
    -------
    (ndarray, ndarray) of complex
        ω⁺ and ω⁻ in rad/s. Below ξ_nc ω⁺ lies in the 4th quadrant; above it
        both are on the negative imaginary axis, ω⁺ = −i(λ_n − g_n(ξ − ξ_nc)^{1/2})
        the one nearer the origin.
    """
    root = np.sqrt(np.asarray(xi_nc - np.asarray(xi, float), complex))
    return -1j * lambda_n + g_n * root, -1j * lambda_n - g_n * root
