"""The physical pole–residue model of an effective-mass spectrum M̃(ω).

With the time dependence e^{-iωt} (Johnson, Hu & Makse, PRE 91, 062208 (2015),
Sec. II A) the response of a real (real-valued in time) linear medium obeys
M̃(−ω*) = M̃(ω)*, so its poles come as an underdamped pair ω_p (4th quadrant)
and −ω_p* (3rd quadrant, the ω⁻ of the paper) with residues A_p and −A_p*, or
as an overdamped root on the negative imaginary axis ω_p = −iγ_p (its own
partner) with a purely imaginary residue i a_p:

    M̃(ω) = M_∞ + Σ_pairs [A_p/(ω − ω_p) − A_p*/(ω + ω_p*)] + Σ_axis i a_p/(ω + iγ_p),

M_∞ real. This is the partial-fraction form of the damped-oscillator sum of
Eq. 4 (for B = K, Eq. 8, each pair is m_n ω_n²(1 − iωξ)/(ω_n²(1 − iωξ) − ω²)).

Modal mass. The contribution of a pole (pair) to the static limit M̃(0),

    m_p = −2 Re(A_p/ω_p)  (pair),        m_p = a_p/γ_p  (axis),

is the modal mass: with proportional damping it is the vertical modal mass
(ẽ_nᵀM^{1/2}1)² of mode n, and Σ_p m_p + M_∞ = M̃(0) = M_grains.

Internally the fit works in the Laplace variable s = −iω, where the same model
is the standard real-system form r/(s − q) + r*/(s − q*) with q = iω_p* and
r = iA_p* (:func:`to_laplace`, :func:`from_laplace`), and on scaled numbers
(ω/ω_ref, M̃/M_ref) for conditioning.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["PoleModel", "to_laplace", "from_laplace"]


@dataclass
class PoleModel:
    """Poles, residues and constant of the model of the module docstring.

    Attributes
    ----------
    poles : ndarray of complex, shape (n,)
        ω_p in rad/s, e^{-iωt}: the 4th-quadrant member of each underdamped pair
        (Re > 0), or −iγ (Re exactly 0) for an overdamped root.
    residues : ndarray of complex, shape (n,)
        A_p in (mass unit)·rad/s (purely imaginary for axis poles).
    constant : float
        M_∞ in the mass unit.
    """

    poles: np.ndarray
    residues: np.ndarray
    constant: float = 0.0
    info: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.poles = np.asarray(self.poles, dtype=complex).ravel()
        self.residues = np.asarray(self.residues, dtype=complex).ravel()
        if self.poles.size != self.residues.size:
            raise ValueError("poles and residues differ in length")
        axis = self.axis
        self.poles = np.where(axis, 1j * self.poles.imag, self.poles)
        self.residues = np.where(axis, 1j * self.residues.imag, self.residues)
        self.constant = float(np.real(self.constant))

    @property
    def axis(self) -> np.ndarray:
        """True for poles on the imaginary axis (overdamped roots)."""
        return self.poles.real == 0

    def __len__(self) -> int:
        return int(self.poles.size)

    def terms(self, omega: np.ndarray) -> np.ndarray:
        """Each pole's (pair's) contribution at ω, shape (k, n).

        Parameters
        ----------
        omega : array of float or complex
            Angular frequency in rad/s.
        """
        w = np.asarray(omega, dtype=complex).ravel()[:, None]
        p, a = self.poles[None, :], self.residues[None, :]
        pair = a / (w - p) - np.conj(a) / (w + np.conj(p))
        single = a / (w - p)
        return np.where(self.axis[None, :], single, pair)

    def __call__(self, omega: np.ndarray) -> np.ndarray:
        """M̃(ω) of the model (mass unit)."""
        if len(self) == 0:
            return np.full(np.size(omega), self.constant, dtype=complex)
        return self.constant + self.terms(omega).sum(axis=1)

    @property
    def modal_mass(self) -> np.ndarray:
        """m_p, each pole's (pair's) contribution to M̃(0), in the mass unit."""
        ratio = self.residues / self.poles
        return np.where(self.axis, -ratio.real, -2.0 * ratio.real)

    @property
    def peak(self) -> np.ndarray:
        """|A_p|/|Im ω_p|: the largest modulus of a pole's own term on the real axis."""
        return np.abs(self.residues) / np.maximum(np.abs(self.poles.imag), 1e-300)

    def take(self, keep: np.ndarray) -> PoleModel:
        """The model with only the poles where ``keep`` is True (same constant)."""
        keep = np.asarray(keep, dtype=bool)
        return PoleModel(self.poles[keep], self.residues[keep], self.constant, dict(self.info))

    def sorted(self) -> PoleModel:
        """Poles in order of |ω_p|."""
        o = np.argsort(np.abs(self.poles), kind="stable")
        return PoleModel(self.poles[o], self.residues[o], self.constant, dict(self.info))


def to_laplace(model: PoleModel) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The model in s = −iω: real poles/residues and complex pair representatives.

    Returns
    -------
    q_real, r_real : ndarray of float
        Real poles q = −γ and residues r = a of the axis poles.
    q_pair, r_pair : ndarray of complex
        One pole of each conjugate pair, the image q = iω_p* of the partner −ω_p*
        (Im q = Re ω_p > 0), and its residue r = iA_p* (:func:`from_laplace` is the
        inverse).
    """
    ax = model.axis
    q_real = (-1j * model.poles[ax]).real
    r_real = (-1j * model.residues[ax]).real
    # pole −ω_p* of the pair maps to q = −i(−ω_p*) = i ω_p*, with Im q = Re ω_p > 0;
    # its residue −A_p* maps to r = −i(−A_p*) = i A_p*.
    q_pair = 1j * np.conj(model.poles[~ax])
    r_pair = 1j * np.conj(model.residues[~ax])
    return q_real, r_real, q_pair, r_pair


def from_laplace(q_real: np.ndarray, r_real: np.ndarray, q_pair: np.ndarray,
                 r_pair: np.ndarray, constant: float) -> PoleModel:
    """Inverse of :func:`to_laplace` (pairs given by a representative with Im q > 0).

    Parameters
    ----------
    q_real, r_real : array of float
        Real poles and residues in s (q < 0 decays).
    q_pair, r_pair : array of complex
        Representatives of the conjugate pairs (Im q > 0) and their residues.
    constant : float
        M_∞.

    Returns
    -------
    PoleModel
    """
    q_pair = np.asarray(q_pair, dtype=complex)
    r_pair = np.asarray(r_pair, dtype=complex)
    flip = q_pair.imag < 0
    q_pair = np.where(flip, np.conj(q_pair), q_pair)
    r_pair = np.where(flip, np.conj(r_pair), r_pair)
    p_pair = np.conj(q_pair / 1j)          # ω_p = conj(q/i): 4th quadrant when Re q < 0
    a_pair = np.conj(r_pair / 1j)
    p_real = 1j * np.asarray(q_real, dtype=float)     # ω = i s
    a_real = 1j * np.asarray(r_real, dtype=float)
    poles = np.concatenate([p_real, p_pair])
    res = np.concatenate([a_real, a_pair])
    m = PoleModel(poles, res, float(constant))
    # exact zeros of Re for the axis poles (PoleModel.axis tests Re == 0)
    m.poles[: p_real.size] = 1j * m.poles[: p_real.size].imag
    return m
