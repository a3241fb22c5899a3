"""Free infinite rail (Timoshenko beam for (v, theta), bar for u): waves and receptance (paper eq. 22).

Conventions (time factor exp(j omega t)): generalised coordinates q = (u, v, theta) with v positive in
the direction of the applied force (down), theta the cross-section rotation (theta = dv/dx without
shear); generalised forces are conjugate to them. The equations of motion of the free rail are

    ES u'' + m w^2 u = -f_u,   kGS (v'' - theta') + m w^2 v = -f_v,
    kGS (v' - theta) + EI theta'' + rho I w^2 theta = -f_theta,

i.e. the paper's L_{x,omega} q = p with p = -f. The free-rail receptance H(x - x') (3 x 3) gives the
displacements at x due to a unit generalised point force at x'; it equals -Gamma* of the paper's
eq. (23) (Gamma* = Gamma J with the operator J of eq. 18 integrated by parts). It is a sum of three
waves exp(-j k_i |x|): the bar wave, the propagating bending wave and the evanescent (above the
cut-off frequency sqrt(kGS / rho I), second propagating) bending wave:

    H(x >= 0) = Phi E(x) A,  H(x <= 0) = M Phi E(|x|) A M,  E(x) = diag(exp(-j k_i x)),

with M = diag(-1, 1, -1) the mirror x -> -x. Each wave is rank one (shape column of Phi, excitation
row of A). Note the paper's typo: its exp(-beta_2 |x|) is the propagating exp(-j beta_2 |x|).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .track import TrackParameters

#: mirror x -> -x acting on (u, v, theta) and on the conjugate forces
MIRROR = np.diag([-1.0, 1.0, -1.0])
#: index of the vertical displacement/force in (u, v, theta)
V = 1
#: what a receptance reads at its receiver (the `response` of receptance.vertical_receptance): unit per newton, meaning
RESPONSES = {
    "w": ("m/N", "rail vertical displacement, positive down"),
    "M": ("N m/N", "rail bending moment -E I dtheta/dx, sagging positive (a downward force sags the rail under it)"),
}


@dataclass(frozen=True)
class FreeRailWaves:
    """The three free-rail waves at each angular frequency (leading axis: frequency).

    k: (nf, 3) complex wavenumbers, rad/m, branch Im(k) <= 0 (outgoing/decaying for exp(-j k |x|)),
       order (bar, propagating bending, evanescent bending).
    shapes: (nf, 3, 3) Phi, column i = (u, v, theta) of wave i travelling to +x; v-entry 1 for bending.
    excitation: (nf, 3, 3) A, row i = amplitude of wave i per unit (f_u, f_v, f_theta) at the source.
    """

    k: np.ndarray
    shapes: np.ndarray
    excitation: np.ndarray

    def propagator(self, distance: np.ndarray) -> np.ndarray:
        """E(distance) diagonal as (..., 3): exp(-j k_i L); distance (m, >= 0) broadcast on axes after nf."""
        distance = np.asarray(distance, dtype=float)
        k = self.k.reshape(self.k.shape[:1] + (1,) * distance.ndim + (3,))
        return np.exp(-1j * k * distance[None, ..., None])


def _outgoing_sqrt(s: np.ndarray, s_lossy: np.ndarray) -> np.ndarray:
    """sqrt(s) on the branch that continues sqrt(s_lossy) with Im <= 0 (limiting absorption)."""
    root = np.sqrt(s.astype(complex))
    lossy = np.sqrt(s_lossy.astype(complex))
    lossy = np.where(lossy.imag > 0, -lossy, lossy)
    return np.where(np.abs(root - lossy) <= np.abs(root + lossy), root, -root)


def _bending_waves(track: TrackParameters, omega: np.ndarray, foundation: np.ndarray | complex = 0.0):
    """Bending wavenumbers k1, k2 and the v-v / v-theta coefficients of each wave in H(x > 0).

    foundation: distributed vertical support stiffness k_f (N/m^2, complex for damping) acting on v,
    0 for the free rail. The k^2 roots s of A s^2 + B s + C = 0 with A = kGS EI,
    B = EI (k_f - m w^2) - kGS rho I w^2, C = (k_f - m w^2)(kGS - rho I w^2) (s1: propagating branch).
    """
    t = track
    ks, ei, rho_i = t.shear_stiffness, t.bending_stiffness, t.rho * t.I

    def roots(w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        w2 = w.astype(complex) ** 2
        b = ei * (foundation - t.m * w2) - ks * rho_i * w2
        c = (foundation - t.m * w2) * (ks - rho_i * w2)
        disc = np.sqrt(b * b - 4 * ks * ei * c)
        return (-b + disc) / (2 * ks * ei), (-b - disc) / (2 * ks * ei)

    s1, s2 = roots(omega)
    lossy1, lossy2 = roots(omega * (1 - 1e-6j))
    k1, k2 = _outgoing_sqrt(s1, lossy1), _outgoing_sqrt(s2, lossy2)
    w2 = omega.astype(complex) ** 2
    split = s1 - s2
    c1 = -1j / (2 * k1) * (ks - rho_i * w2 + ei * s1) / (ks * ei * split)
    c2 = 1j / (2 * k2) * (ks - rho_i * w2 + ei * s2) / (ks * ei * split)
    return k1, k2, c1, c2, 1 / (2 * ei * split)


def check_response(response: str) -> None:
    """Refuse a response that is not one of RESPONSES (ValueError naming it)."""
    if response not in RESPONSES:
        raise ValueError(f"response must be one of {', '.join(RESPONSES)}, got {response!r}")


def response_row(track: TrackParameters, waves: FreeRailWaves, response: str) -> np.ndarray:
    """What each wave of unit amplitude gives at the receiver, (nf, 3): its v (m/m) for "w", its sagging moment
    -E I theta' = j k E I theta (N m/m) for "M" (the bar wave bends nothing). Both are even under the mirror
    x -> -x (v is, theta and d/dx both change sign), so one row serves waves going either way."""
    check_response(response)
    if response == "w":
        return waves.shapes[:, V, :]
    return 1j * waves.k * track.bending_stiffness * waves.shapes[:, 2, :]


def free_rail_waves(track: TrackParameters, omega: np.ndarray) -> FreeRailWaves:
    """Wavenumbers, shapes and point-force excitations of the free rail at angular frequencies omega (rad/s > 0)."""
    omega = np.atleast_1d(np.asarray(omega))
    if np.any(omega.real <= 0):
        raise ValueError("free-rail waves need omega > 0 (the free rail has rigid-body modes at 0)")
    t = track
    k1, k2, c1, c2, b1 = _bending_waves(t, omega)
    b2 = -b1
    k_bar = _outgoing_sqrt(t.rho / t.E * omega.astype(complex) ** 2, t.rho / t.E * (omega * (1 - 1e-6j)) ** 2)
    nf = omega.shape[0]
    shapes = np.zeros((nf, 3, 3), complex)
    excitation = np.zeros((nf, 3, 3), complex)
    shapes[:, 0, 0] = 1.0
    excitation[:, 0, 0] = -1j / (2 * k_bar * t.E * t.S)
    for i, (c, b) in enumerate(((c1, b1), (c2, b2)), start=1):
        shapes[:, 1, i] = 1.0
        shapes[:, 2, i] = -b / c
        excitation[:, i, 1] = c
        excitation[:, i, 2] = b
    return FreeRailWaves(np.stack([k_bar, k1, k2], axis=1), shapes, excitation)


def beam_on_foundation_receptance(track: TrackParameters, r: np.ndarray, omega: np.ndarray,
                                  foundation: np.ndarray, response: str = "w") -> np.ndarray:
    """Receptance (nf, nr) of the Timoshenko rail on a distributed vertical support at distances r (m) from the force:
    the displacement (m/N) or the sagging moment (N m/N) per `response` (RESPONSES).

    foundation: (nf,) complex stiffness per length, N/m^2 (e.g. the smeared support K_vv / d).
    With a positive static foundation this is finite at omega -> 0, unlike the free rail. The moment has its kink at
    r = 0 (its slope jumps by the unit shear, 1/2 each side); the displacement its shear kink.
    Each wave's rotation per unit force is -b_i (b_2 = -b_1, so theta(0) = 0), whatever the foundation (it acts on v).
    """
    check_response(response)
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    k1, k2, c1, c2, b1 = _bending_waves(track, omega, np.asarray(foundation))
    dist = np.abs(np.asarray(r, dtype=float))[None, :]
    wave1, wave2 = np.exp(-1j * k1[:, None] * dist), np.exp(-1j * k2[:, None] * dist)
    if response == "w":
        return c1[:, None] * wave1 + c2[:, None] * wave2
    moment = -1j * track.bending_stiffness * b1[:, None]  # -E I d/dx of theta = -b1 (wave1 - wave2), x > 0
    return moment * (k1[:, None] * wave1 - k2[:, None] * wave2)


def free_rail_receptance(track: TrackParameters, x: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Free-rail receptance H(x) (nf, nx, 3, 3): displacement (u, v, theta) at x per unit force at 0, m/N etc."""
    waves = free_rail_waves(track, omega)
    return receptance_from_waves(waves, np.asarray(x, dtype=float))


def response_from_waves(waves: FreeRailWaves, row: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The free rail's response (a mirror-even `row` of :func:`response_row`) at offsets x (any shape) per unit
    generalised force (f_u, f_v, f_theta) at 0: (nf, *x.shape, 3)."""
    x = np.asarray(x, dtype=float)
    prop = waves.propagator(np.abs(x))  # (nf, *x, 3)
    nd = x.ndim
    amp = waves.excitation.reshape(waves.excitation.shape[:1] + (1,) * nd + (3, 3))
    out = np.einsum("fi,f...i,f...ib->f...b", row, prop, amp)
    return np.where((x < 0)[None, ..., None], out @ MIRROR, out)


def receptance_from_waves(waves: FreeRailWaves, x: np.ndarray) -> np.ndarray:
    """H(x) for an array of offsets x (any shape): result (nf, *x.shape, 3, 3)."""
    x = np.asarray(x, dtype=float)
    prop = waves.propagator(np.abs(x))  # (nf, *x, 3)
    nd = x.ndim
    phi = waves.shapes.reshape(waves.shapes.shape[:1] + (1,) * nd + (3, 3))
    amp = waves.excitation.reshape(waves.excitation.shape[:1] + (1,) * nd + (3, 3))
    h = np.einsum("...ai,...i,...ib->...ab", phi, prop, amp)
    mirrored = MIRROR @ h @ MIRROR
    return np.where((x < 0)[None, ..., None, None], mirrored, h)
