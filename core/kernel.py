"""GreenKernel: the precomputed, tabulated temporal Green's function of a track (runtime: numpy only).

The runtime needs, for every receiver x, source xi and lag l = 0..M-1 (time l dt), the discrete kernel

    K_l(x, xi) = w_l dt g(x, xi, l dt)  (m/N per sample),   w = (1/2, 1, 1, ..., 1, 1/2 + tail),

so that w(x, t_n) = sum_l K_l(x, xi_{n-l}) P_{n-l} is eq. (6) by the trapezoidal rule. The last lag
carries the rest of the static flexibility (tail = R(x, xi, 0) - sum_l w_l dt g), so a force that
has stood still for the whole memory gives exactly the static deflection.

Tabulation (the track is periodic in d, so a source bay suffices):

* reference part g_ref(|x - xi|, t): the same Timoshenko rail on the smeared support K_vv(omega)/d.
  It carries the slope jump of g at x = xi (the shear force jump) and nothing else; tabulated in
  r = |x - xi| >= 0 on a fine grid, so interpolation never straddles the kink.
* range: the kernel is tapered to zero over the last ``taper`` metres of the influence range (a quintic
  smoothstep in |x - xi|, :func:`range_taper`), so that it stays smooth where it is cut.
* support part g - g_ref: smooth except where receiver or source sits on a sleeper, which are
  the ends of each bay; tabulated on nodes covering [0, d] in the source's and the receiver's
  bay-local coordinates (p, y) for bay offsets n = -B..B, interpolated with 4-point cubic Lagrange
  stencils that stay inside a bay.
* far field (the fast method, far_field.py): from lag L (``near_lags``) on, the kernel between the
  track-fixed nodes of source and receiver is a sum of common decaying poles,
  K_l(node p of bay b, node y of bay b + n) = Re sum_q C_q(n, p, y) lambda_q^(l - L)  for l >= L,
  fitted by ESPRIT on the compressed time functions, with the residues' static sums constrained to the
  exact static flexibility; the series runs on for ever (no memory cut-off) and decays by itself. The far
  field takes samples in batches of :data:`FAR_BATCH`, so the fast method reads the tables below lag L and the
  pole sums of lags L .. L + FAR_BATCH - 1 (``near_span``) on the support layout.
* storage: the mirror x -> -x halves the sources (p <= d/2); the support part's time axis is
  compressed by a truncated SVD (the measured error is in the metadata). One file format, read by
  both runtimes (the native one in rail_kernel.c): ``kernel.bin``, little-endian, a fixed header
  (:data:`FILE_HEADER`: magic, version, metadata length, the array shapes, d, dt, reference step,
  influence range, kernel hash, checksum), the float32 arrays (the far-field residues as re, im pairs
  [2B+1][J+1 p][J+1 y][Q]), the float64 poles (re, im), then the JSON metadata padded to whole
  32-bit words. The checksum is the sum of all words after the header times (2 i + 1), mod 2^64.
"""

from __future__ import annotations

import hashlib
import json
import math
import struct
from typing import Sequence
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import NamedTuple

import numpy as np

FORMAT_VERSION = 4  # bump whenever tabulation or layout changes: it is part of the cache key
FAR_BATCH = 8  # samples the far field takes in at a time (rail_kernel.h's RG_FAR_BATCH; far_field.py)
#: lambda^k is tabled for k = -1 .. FAR_POWERS (RG_FAR_POWERS): the far field's decays and pole weights of communication
#: steps up to FAR_POWERS - 2 FAR_BATCH samples (6 ms at 25 us) need no complex power of their own
FAR_POWERS = 256
#: far-field modes per kHz of band when KernelSettings.far_modes is None: the pole count the fit needs grows with
#: the band (48 modes at 2.2 kHz and 96 at 4.4 kHz fit the paper track's kernel past lag L to ~1e-4 of its peak;
#: 48 at 4.4 kHz only to 5e-3)
MODES_PER_KHZ = 48 / 2.2
#: the band may reach this fraction of the Nyquist frequency 1 / (2 dt) (the kernel is sampled at dt)
NYQUIST_FRACTION = 0.9
STENCILS_KEPT = 64  # point stencils a kernel remembers (the positions of the last steps)
#: what a kernel's receivers read (KernelSettings.quantity): the quantity's unit (per newton of force it is the kernel's
#: unit over N), its meaning; the sleeper quantities hold for receivers at sleepers ((k + 1/2) d) only
KERNEL_QUANTITIES = {
    "w": ("m", "rail vertical displacement, positive down"),
    "v": ("m/s", "rail vertical velocity, positive down"),
    "a": ("m/s2", "rail vertical acceleration, positive down"),
    "z_sleeper": ("m", "sleeper vertical displacement, positive down"),
    "Q_pad": ("N", "vertical rail-seat force (rail pad on sleeper), positive pressing the sleeper down"),
    "Q_ballast": ("N", "vertical ballast force (sleeper on ballast), positive pressing the ballast"),
    "M": ("N.m", "rail bending moment, sagging positive"),
}
SLEEPER_QUANTITIES = ("Q_pad", "Q_ballast", "z_sleeper")
#: the quantities an FMU's observers may read besides w (each a kernel and a stream of its own), in output order
OBSERVER_QUANTITIES = ("v", "a", "M")
#: how kernels of the other quantities are tabulated (part of their cache key): 2 (z_sleeper, Q_ballast, M)
QUANTITY_RULE = 2
#: the rail's velocity and acceleration: lag derivatives of a displacement kernel whose reference part takes the near
#: band (KernelSettings.near_band) near the source; their rule (cache key) is 3: third-order lag differences, near band
TIME_DERIVATIVES = ("v", "a")
TIME_DERIVATIVE_RULE = 3
#: the quantities that carry the rail's velocity at the source, so take the near band there: v, a, and the rail-seat
#: force through its pad damper (c_pad times the v kernel: the damper's jump as a load passes); Q_pad's rule is 4
NEAR_BAND_QUANTITIES = (*TIME_DERIVATIVES, "Q_pad")
PAD_DAMPER_RULE = 4
#: near lags by quantity, in multiples of near_time's (part of rule 3): the acceleration's far field (a second lag
#: derivative, of the band edge's ringing too) is fitted from 1.6 ms on at the defaults (from 0.8 ms its moving-load
#: response is 5 % off, 2 % from 1.6 ms: docs/sleepers-and-defects.md, observer quantities)
NEAR_TIME_FACTORS = {"a": 2}
FILE_MAGIC = b"RGKERNEL"
FILE_VERSION = 3  # RG_KERNEL_VERSION in rail_kernel.h
#: magic, version, metadata bytes, (M, rank, 2B+1, H, J+1, reference rank, Jr+1, poles Q, near lags L), d, dt,
#: reference step, range, taper, kernel hash, checksum
FILE_HEADER = struct.Struct("<8sII9q5d64sQ")
STORED = ("time_basis", "space_basis", "reference_time", "reference_space")  # in file order
#: the cubic Lagrange weights of :func:`_stencil` as polynomials: w_a(s) = sum_k s^k LAGRANGE_POWERS[k, a]
LAGRANGE_POWERS = np.array([[1.0, 0.0, 0.0, 0.0], [-11 / 6, 3.0, -1.5, 1 / 3], [1.0, -2.5, 2.0, -0.5],
                            [-1 / 6, 0.5, -0.5, 1 / 6]])


class KernelFileError(ValueError):
    """A kernel file that is corrupt, of another format version, or for another track/settings."""


@dataclass(frozen=True)
class KernelSettings:
    """How a kernel is tabulated. Times in s, lengths in m, frequencies in Hz."""

    dt: float = 2.5e-5
    memory: float = 0.1
    influence_range: float = 6.0
    taper: float = 1.0
    f_max: float = 4400.0  # Hz: the band (docs/kernel.md, the band: why 4400, not the paper's 2200)
    df: float = 1.0
    grid_step: float = 0.05
    reference_step: float = 0.01
    svd_tolerance: float = 1e-6
    near_time: float = 0.8e-3  # s: the near lags (32 at 25 us; 1.25e-3: 24 % more instructions a step)
    far_modes: int | None = None  # ESPRIT modes of the far-field fit (poles: half); None: scaled with the band
    quantity: str = "w"  # what the receivers read (KERNEL_QUANTITIES): the receptance times its transfer function
    #: Hz: the band of the v, a (and Q_pad's damper) kernels' reference part near the source (kernel_build.NEAR_FIELD),
    #: where a passing load's shear kink lives; None: the widest band dt allows (NYQUIST_FRACTION of its Nyquist
    #: frequency, on the df grid); the other quantities take f_max throughout (docs/sleepers-and-defects.md)
    near_f_max: float | None = None

    def __post_init__(self) -> None:
        for name in ("dt", "memory", "influence_range", "f_max", "df", "grid_step", "reference_step"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and np.isfinite(value) and value > 0):
                raise ValueError(f"kernel setting {name} must be a positive number, got {value!r}")
        if not self.taper < self.influence_range:
            raise ValueError(f"taper ({self.taper} m) must be shorter than the influence range ({self.influence_range} m)")
        if not 0 <= self.svd_tolerance < 1e-2:
            raise ValueError(f"svd_tolerance must be in [0, 1e-2), got {self.svd_tolerance!r}")
        if self.n_lags < 2:
            raise ValueError(f"memory ({self.memory} s) must hold at least 2 steps of dt ({self.dt} s)")
        if not 2 <= self.near_lags <= self.n_lags // 4:
            raise ValueError(f"near_time ({self.near_time} s) must hold 2 .. memory/4 steps of dt ({self.dt} s)")
        if not (self.far_modes is None or (isinstance(self.far_modes, int) and 2 <= self.far_modes <= 256)):
            raise ValueError(f"far_modes must be an integer in 2..256 (or None: scaled with the band), "
                             f"got {self.far_modes!r}")
        if self.quantity not in KERNEL_QUANTITIES:
            raise ValueError(f"kernel quantity must be one of {', '.join(KERNEL_QUANTITIES)}, got {self.quantity!r}")
        if not self.f_max <= NYQUIST_FRACTION / (2 * self.dt):
            raise ValueError(f"f_max ({self.f_max:g} Hz) must be at most {NYQUIST_FRACTION:g} of the Nyquist frequency "
                             f"of dt ({1 / (2 * self.dt):g} Hz): lower --f-max or take a shorter --dt")
        if self.near_f_max is not None and not (isinstance(self.near_f_max, (int, float)) and
                                                self.f_max <= self.near_f_max <= NYQUIST_FRACTION / (2 * self.dt)):
            raise ValueError(f"near_f_max must be a band from f_max ({self.f_max:g} Hz) to {NYQUIST_FRACTION:g} of the "
                             f"Nyquist frequency of dt ({1 / (2 * self.dt):g} Hz), got {self.near_f_max!r}")

    @property
    def n_lags(self) -> int:
        """M = memory / dt (rounded)."""
        return int(round(self.memory / self.dt))

    @property
    def fit_modes(self) -> int:
        """ESPRIT modes of the far-field fit: far_modes, or MODES_PER_KHZ per kHz of band (even, rounded up; at most
        256, which bands above 11.7 kHz would exceed: their fit error, in the metadata, shows what that costs)."""
        if self.far_modes is not None:
            return self.far_modes
        return min(256, 2 * math.ceil(MODES_PER_KHZ * self.f_max / 2000.0))

    @property
    def near_band(self) -> float | None:
        """Hz: the band of the reference part near the source for NEAR_BAND_QUANTITIES: near_f_max, or the widest
        multiple of df up to NYQUIST_FRACTION of dt's Nyquist frequency (at least f_max); None for the other
        quantities (f_max throughout)."""
        if self.quantity not in NEAR_BAND_QUANTITIES:
            return None
        if self.near_f_max is not None:
            return float(self.near_f_max)
        widest = self.df * math.floor(NYQUIST_FRACTION / (2 * self.dt) / self.df * (1 + 1e-12))
        return max(float(widest), self.f_max)

    @property
    def near_lags(self) -> int:
        """L = near_time / dt (rounded; times NEAR_TIME_FACTORS for the acceleration): the lags the fast method
        convolves exactly."""
        return int(round(self.near_time * NEAR_TIME_FACTORS.get(self.quantity, 1) / self.dt))

    def content_hash(self, track_hash: str) -> str:
        """Hash of track + settings + format: the kernel cache key."""
        settings = asdict(self)
        if self.quantity == "w":  # the displacement kernel keeps the key it had before kernels of other quantities
            del settings["quantity"]
        else:
            settings["quantity_rule"] = (TIME_DERIVATIVE_RULE if self.quantity in TIME_DERIVATIVES else
                                         PAD_DAMPER_RULE if self.quantity == "Q_pad" else QUANTITY_RULE)
        if self.quantity not in NEAR_BAND_QUANTITIES:  # the near band is theirs alone: the others keep their keys
            del settings["near_f_max"]
        payload = json.dumps({"track": track_hash, "settings": settings, "format": FORMAT_VERSION}, sort_keys=True)
        return hashlib.sha256(payload.encode()).hexdigest()


def observer_quantities(names: Sequence[str]) -> tuple[str, ...]:
    """The observer quantities named (any of :data:`OBSERVER_QUANTITIES`, each once), in that order; ValueError
    naming a bad one."""
    for name in names:
        if name not in OBSERVER_QUANTITIES:
            raise ValueError(f"--observer-quantities: {name!r} is not one of {', '.join(OBSERVER_QUANTITIES)}")
    if len(set(names)) != len(names):
        raise ValueError(f"--observer-quantities: a quantity named twice in {', '.join(names)}")
    return tuple(q for q in OBSERVER_QUANTITIES if q in names)


def complex_pairs(values: np.ndarray) -> np.ndarray:
    """Complex values as float (re, im) pairs along a new last axis: how files and states store them."""
    return np.stack([values.real, values.imag], axis=-1)


def from_pairs(pairs: np.ndarray) -> np.ndarray:
    """The complex values of :func:`complex_pairs` output."""
    return pairs[..., 0] + 1j * pairs[..., 1]


def range_taper(distance: np.ndarray, influence_range: float, taper: float) -> np.ndarray:
    """1 up to influence_range - taper, then 1 - s^3 (10 - 15 s + 6 s^2) (smoothstep, s the fraction of the
    taper passed: zero slope and curvature at both ends) down to 0 at influence_range, 0 beyond (m)."""
    phase = (np.asarray(distance, float) - (influence_range - taper)) / taper
    if np.all(phase <= 0.0):  # the common case: nothing to taper (1 exactly, as the polynomial gives it)
        return np.ones_like(phase)
    s = np.minimum(np.maximum(phase, 0.0), 1.0)
    return 1.0 - s * s * s * (10.0 - 15.0 * s + 6.0 * s * s)


def _stencil(u: np.ndarray, last: int) -> tuple[np.ndarray, np.ndarray]:
    """First node index (0..last-3) and 4 cubic Lagrange weights for coordinate u in node units."""
    first = np.minimum(np.maximum(np.floor(u).astype(np.int64) - 1, 0), last - 3)
    s = u - first
    s1, s2, s3 = s - 1, s - 2, s - 3
    weights = np.empty(np.shape(s) + (4,))
    weights[..., 0] = -s1 * s2 * s3 / 6  # the operations, in order, of rail_kernel.h's LAGRANGE_WEIGHTS
    weights[..., 1] = s * s2 * s3 / 2
    weights[..., 2] = -s * s1 * s3 / 2
    weights[..., 3] = s * s1 * s2 / 6
    return first, weights


def _point_stencil(u: float, last: int) -> tuple[int, float, float, float, float]:
    """:func:`_stencil` of one coordinate in Python floats (the same operations: the same numbers)."""
    first = min(max(math.floor(u) - 1, 0), last - 3)
    s = u - first
    s1, s2, s3 = s - 1, s - 2, s - 3
    return first, -s1 * s2 * s3 / 6, s * s2 * s3 / 2, -s * s1 * s3 / 2, s * s1 * s2 / 6


class Stencils(NamedTuple):
    """Stencils of a few points (the receivers of a sum): bays, first nodes (Python ints), weights (R, 4)."""

    bay: list[int]
    first: list[int]
    weights: np.ndarray


class LagTables(NamedTuple):
    """A flat buffer of support lags then reference lags, as :meth:`GreenKernel.window_sum` reads them."""

    flat: np.ndarray
    support_rows: np.ndarray  # (16, lags): flat index of each lag's 4 x 4 block (corner at 0)
    reference_rows: np.ndarray  # (4, lags): flat index of each lag's reference stencil (first node 0)
    pole_from: int  # the first lag whose support entries are the poles' (no range taper; n_lags: none)


def _joint_tables(support: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """support then reference, flat: the buffer :func:`expand_arrays` keeps them in (else a joint copy)."""
    base = support.base
    address = (lambda a: a.__array_interface__["data"][0])  # noqa: E731
    if (base is not None and base is reference.base and base.ndim == 1 and base.size == support.size + reference.size
            and address(support) == address(base) and address(reference) == address(base) + support.nbytes):
        return base
    return np.concatenate([support.ravel(), reference.ravel()])


@dataclass
class GreenKernel:
    """Tabulated discrete kernel K_l(x, xi) of one track (see module docstring). Arrays are read-only.

    support: (M, 2B+1, J+1, J+1) over (lag, bay offset n + B, source node p_j, receiver node y_i), m/N.
    reference: (M, Jr+1) over (lag, r node), m/N.
    poles: (Q,) complex lambda_q (|lambda| < 1, per kernel dt); residues: (2B+1, J+1, J+1, Q) complex C_q, m/N;
    near_lags: L, the first far-field lag; n_lags: M. A kernel loaded for the fast method alone tabulates only
    the lags below L (``tabulated_lags``), so its memory does not grow with M.
    """

    spacing: float
    dt: float
    support: np.ndarray
    reference: np.ndarray
    reference_step: float
    metadata: dict
    poles: np.ndarray
    residues: np.ndarray
    near_lags: int
    n_lags: int

    def __post_init__(self) -> None:
        """The index arithmetic of :meth:`window_sum`, once (flat tables, row strides, the 4 x 4 block)."""
        lags, bays, nodes, _ = self.support.shape
        self._nodes, self._node_step = nodes, self.spacing / (nodes - 1)
        self._block = (np.arange(4)[:, None] * nodes + np.arange(4)).reshape(16, 1)  # p node a, y node b
        self._exact_tables = self._lag_tables(_joint_tables(self.support, self.reference), lags, self.n_lags)
        self._untapered = self.influence_range - self.taper  # distances (m) the range taper leaves at 1
        self._fast: LagTables | None = None  # see _fast_tables (built when first read)
        self._far_powers: np.ndarray | None = None  # see far_powers
        self._stencils_seen: dict[float, tuple[int, int, float, float, float, float]] = {}  # of point_stencil

    def _lag_tables(self, flat: np.ndarray, lags: int, pole_from: int) -> LagTables:
        """:class:`LagTables` over a flat buffer of `lags` support lags then as many reference lags."""
        bays, nodes, reference_nodes = self.support.shape[1], self._nodes, self.reference.shape[1]
        support_size = lags * bays * nodes * nodes
        return LagTables(flat, self._block + np.arange(lags) * (bays * nodes * nodes),
                         np.arange(4)[:, None] + np.arange(lags) * reference_nodes + support_size, pole_from)

    @property
    def tabulated_lags(self) -> int:
        """Lags in the tables: M, or L for a kernel loaded with ``fast_only``."""
        return self.support.shape[0]

    @property
    def near_span(self) -> int:
        """L + FAR_BATCH (at most M): the lags the fast method sums from its tables (rail_kernel.c's near_span)."""
        return min(self.near_lags + FAR_BATCH, self.n_lags)

    @property
    def influence_range(self) -> float:
        """Receiver-source distance (m) beyond which the kernel is taken as zero."""
        return float(self.metadata["settings"]["influence_range"])

    @property
    def taper(self) -> float:
        """Length (m) over which the kernel is tapered to zero before the influence range."""
        return float(self.metadata["settings"]["taper"])

    @property
    def bays(self) -> int:
        """B: the support part covers receiver bays n = -B..B around the source's bay."""
        return (self.support.shape[1] - 1) // 2

    @property
    def reach(self) -> float:
        """m: a source sample farther from a receiver weighs nothing there, max(range, (B + 2) d): beyond the range
        the taper is 0, and two points more than B + 1 bays apart are more than B bays apart, beyond the tables'
        bay offsets (the far field's too); one more bay for the rounding of the bays."""
        return max(self.influence_range, (self.bays + 2) * self.spacing)

    @property
    def node_step(self) -> float:
        return self.spacing / (self.support.shape[2] - 1)

    def source_stencil(self, xi: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Bay index, first p node and weights (..., 4) of source positions xi (m)."""
        bay = np.floor(np.asarray(xi) / self.spacing + 0.5).astype(np.int64)
        local = xi - (bay - 0.5) * self.spacing
        first, weights = _stencil(local / self.node_step, self.support.shape[2] - 1)
        return bay, first, weights

    def point_stencil(self, x: float) -> tuple[int, int, float, float, float, float]:
        """:meth:`source_stencil` of one position x (m) in Python numbers: bay, first node, 4 weights."""
        stencil = self._stencils_seen.get(x)  # a step asks for the stencils of the same few positions again
        if stencil is None:
            if len(self._stencils_seen) >= STENCILS_KEPT:
                self._stencils_seen.clear()
            bay = math.floor(x / self.spacing + 0.5)
            stencil = bay, *_point_stencil((x - (bay - 0.5) * self.spacing) / self._node_step, self._nodes - 1)
            self._stencils_seen[x] = stencil
        return stencil

    def point_stencils(self, xs: list[float]) -> Stencils:
        """:meth:`point_stencil` of a few positions (m): cheaper than numpy for a handful."""
        stencils = [self.point_stencil(x) for x in xs]
        return Stencils([s[0] for s in stencils], [s[1] for s in stencils],
                        np.array([s[2:] for s in stencils]).reshape(-1, 4))

    def source_keys(self, bay, first):
        """A source stencil's part of the flat support-table index of :meth:`window_sum` (ints or int arrays)."""
        return first * self._nodes - bay * self._nodes**2

    def window_sum(self, lag: int, receivers: np.ndarray, stencils: Stencils, xi: np.ndarray, force: np.ndarray,
                   keys: np.ndarray, amounts: np.ndarray, fast: bool = False,
                   pairs: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """sum_l K_{lag + l}(receiver r, xi[j, l]) force[j, l] (m) for every (r, j), or for the (receiver, source)
        indices of `pairs` (the others 0): (R, N), over a window of W consecutive kernel lags (below
        ``tabulated_lags``); :meth:`combined`'s numbers up to rounding. receivers (R,) m, their
        :meth:`point_stencils`; xi, force (N, W) m, N; the sources' :meth:`source_keys` (N, W) int and stencil
        weights times force (4, N, W) N. fast: the fast method's kernel (:meth:`_fast_tables`): from lag L on (below
        ``near_span``) Re sum_q C_q lambda_q^(l - L) between the stencils' nodes, as the far field has them (no
        reference part, no range taper, every bay offset -B..B).

        Per (receiver, source, lag) the 16 support-block entries and the 4 reference-stencil entries are gathered
        at once from the joint table and contracted with their weights (force and range taper included). The
        small axes lead: numpy's inner loops run over the lags. Each pair's numbers are the same bits either way."""
        n_r, (n, width) = receivers.size, xi.shape
        if width == 0 or (pairs is not None and pairs[0].size == 0):
            return np.zeros((n_r, n))
        receiver_keys, weights = self._receiver_keys(stencils), stencils.weights
        if pairs is None:  # receivers (R, 1, 1) against sources (1, N, W)
            x, receiver_keys = receivers[:, None, None], receiver_keys[:, None, None]
            xi, force, keys, amounts = xi[None], force[None], keys[None], amounts[:, None]
        else:  # pair p: receiver r[p] (P, 1, 1) against source j[p] (P, 1, W)
            r, j = pairs if pairs[0].size > 1 or n_r * n == 1 else (np.repeat(pairs[0], 2), np.repeat(pairs[1], 2))
            # (a lone pair twice: numpy would fold its two summed axes into one sum, in another order)
            x, receiver_keys, weights = receivers[r, None, None], receiver_keys[r, None, None], weights[r]
            xi, force, keys, amounts = xi[j, None], force[j, None], keys[j, None], amounts[:, j, None]
        shape = (x.shape[0], xi.shape[1], width)  # (R, N, W) or (P, 1, W)
        tables = self._fast_tables() if fast else self._exact_tables
        distance = np.abs(x - xi)
        index, factors = np.empty((20, *shape), np.int64), np.empty((24, *shape))
        rows = tables.support_rows[:, None, None, lag: lag + width] + receiver_keys  # (16, R or P, 1, W)
        np.add(keys, rows, out=index[:16])
        self._block_factors(amounts, weights, out=factors[:16])
        u = distance / self.reference_step
        first = (u - 1.0).astype(np.int64)  # max(floor(u) - 1, 0), as _stencil (inside the range: far from its end)
        s = u - first
        np.add(first, tables.reference_rows[:, None, None, lag: lag + width], out=index[16:])
        powers = factors[20:]  # force s^k: with LAGRANGE_POWERS the weights, force included
        powers[0] = force
        for k in (1, 2, 3):
            np.multiply(powers[k - 1], s, out=powers[k])
        np.dot(LAGRANGE_POWERS.T, powers.reshape(4, -1), out=factors[16:20].reshape(4, -1))
        if np.maximum.reduce(distance, axis=None) > self._untapered:  # else the taper is 1 exactly, all inside
            self._taper(distance, keys + receiver_keys, np.arange(lag, lag + width) >= tables.pole_from, index, factors)
        sums = np.einsum("krjl,krjl->rj", tables.flat.take(index), factors[:20])
        if pairs is None:
            return sums
        total = np.zeros((n_r, n))
        total[r, j] = sums[:, 0]
        return total

    def _taper(self, distance: np.ndarray, corners: np.ndarray, poles: np.ndarray, index: np.ndarray,
               factors: np.ndarray) -> None:
        """:meth:`window_sum`'s range taper: the tables' lags times the taper (0 beyond the range), the poles' lags
        (where `poles`) times 1 inside bay offsets -B..B and 0 outside; entries outside the tables read index 0."""
        taper = range_taper(distance, self.influence_range, self.taper)
        inside = (corners >= 0) & (corners < (2 * self.bays + 1) * self._nodes**2)  # bay offset -B..B
        factors[:16] *= np.where(poles, inside, taper)
        factors[16:20] *= taper
        index[:16] *= inside
        index[16:] *= distance <= self.influence_range

    def _receiver_keys(self, stencils: Stencils) -> np.ndarray:
        """(R,) int: the receivers' part of the flat index, within a lag's support block, of a (receiver, source
        sample) pair's corner (bay offset, p0, y0); the sources' :meth:`source_keys` are the other part."""
        return np.array([(bay + self.bays) * self._nodes**2 + y for bay, y in zip(stencils.bay, stencils.first)])

    @staticmethod
    def _block_factors(amounts: np.ndarray, weights: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The 16 = 4 p x 4 y weights of each pair's support block, (source weights times force: amounts (4, 1 or
        R, N, W) N) times (receiver weights: (R, 4)), into out (16, R, N, W)."""
        np.multiply(amounts[:, None], weights.T[None, :, :, None, None], out=out.reshape(4, 4, *out.shape[1:]))
        return out

    def far_powers(self) -> np.ndarray:
        """lambda_q^k (FAR_POWERS + 2, Q) for k = -1 .. FAR_POWERS (row k + 1), built when first asked for."""
        if self._far_powers is None:
            self._far_powers = np.array([1.0 / self.poles] + [self.poles ** k for k in range(FAR_POWERS + 1)])
        return self._far_powers

    def _fast_tables(self) -> LagTables:
        """The fast method's tables: the support's lags below L then the poles' lags L .. near_span - 1, Re sum_q
        C_q lambda_q^(l - L) on the support layout; the reference's lags below L then zeros (the poles hold it)."""
        if self._fast is None:
            near, span = self.near_lags, self.near_span
            powers = self.far_powers()[1: span - near + 1]  # lambda^l, l = 0 .. span - L - 1: (l, Q)
            poles = np.einsum("npyq,lq->lnpy", self.residues, powers).real  # (l, 2B+1, J+1 p, J+1 y)
            reference = np.zeros((span, self.reference.shape[1]))
            reference[:near] = self.reference[:near]
            flat = np.concatenate([self.support[:near].ravel(), poles.ravel(), reference.ravel()])
            self._fast = self._lag_tables(flat, span, near)
        return self._fast

    def evaluate(self, x: np.ndarray, xi: np.ndarray, lag: np.ndarray) -> np.ndarray:
        """K_lag(x, xi), m/N, for broadcastable arrays of receivers x (m), sources xi (m), lags (int)."""
        x, xi, lag = np.broadcast_arrays(np.asarray(x, float), np.asarray(xi, float), np.asarray(lag))
        bay_s, p0, wp = self.source_stencil(xi)
        bay_r, y0, wy = self.source_stencil(x)
        return self.combined(lag, bay_r - bay_s, p0, wp, y0, wy, np.abs(x - xi))

    def combined(self, lag: np.ndarray, offset: np.ndarray, p0: np.ndarray, wp: np.ndarray, y0: np.ndarray,
                 wy: np.ndarray, distance: np.ndarray) -> np.ndarray:
        """Support + reference parts from precomputed stencils, tapered to zero at the influence range."""
        total = self._support_sum(lag, offset, p0, wp, y0, wy) + self._reference_sum(lag, distance)
        return total * range_taper(distance, self.influence_range, self.taper)

    def _support_sum(self, lag: np.ndarray, offset: np.ndarray, p0: np.ndarray, wp: np.ndarray,
                     y0: np.ndarray, wy: np.ndarray) -> np.ndarray:
        inside = np.abs(offset) <= self.bays
        blocks = self._support_windows[lag, np.clip(offset + self.bays, 0, 2 * self.bays), p0, y0]  # (..., 4, 4)
        total = np.einsum("...a,...ab,...b->...", wp, blocks, wy)
        return np.where(inside, total, 0.0)

    def _reference_sum(self, lag: np.ndarray, r: np.ndarray) -> np.ndarray:
        n_r = self.reference.shape[1]
        r0, wr = _stencil(r / self.reference_step, n_r - 1)
        inside = r <= (n_r - 1) * self.reference_step
        return np.where(inside, np.einsum("...c,...c->...", self._reference_windows[lag, r0], wr), 0.0)

    @property
    def _support_windows(self) -> np.ndarray:
        """Read-only view (M, 2B+1, J-2, J-2, 4, 4): the 4 x 4 stencil block at each first node."""
        m, nb, nn, _ = self.support.shape
        s = self.support.strides
        return np.lib.stride_tricks.as_strided(self.support, (m, nb, nn - 3, nn - 3, 4, 4),
                                               (s[0], s[1], s[2], s[3], s[2], s[3]), writeable=False)

    @property
    def _reference_windows(self) -> np.ndarray:
        """Read-only view (M, Jr-2, 4) of the reference table's 4-node stencils."""
        m, n_r = self.reference.shape
        s = self.reference.strides
        return np.lib.stride_tricks.as_strided(self.reference, (m, n_r - 3, 4), (s[0], s[1], s[1]), writeable=False)

    # ---- storage -------------------------------------------------------------------------------------
    def save(self, path: str | Path, compressed: dict[str, np.ndarray]) -> None:
        """Write ``compressed`` arrays (see :func:`expand_arrays`) and the metadata as kernel.bin, atomically."""
        path = Path(path)
        time_basis, space_basis = compressed["time_basis"], compressed["space_basis"]
        reference_space = compressed["reference_space"]
        kernel_hash = str(self.metadata["kernel_hash"]).encode()
        if len(kernel_hash) != 64:
            raise ValueError(f"kernel hash {kernel_hash!r} is not 64 hex digits")
        residues = complex_pairs(self.residues)
        payload = np.concatenate([np.ascontiguousarray(compressed[name], "<f4").ravel() for name in STORED]
                                 + [np.ascontiguousarray(residues, "<f4").ravel()])
        poles = np.ascontiguousarray(complex_pairs(self.poles), "<f8")
        meta = json.dumps(dict(self.metadata, format_version=FORMAT_VERSION)).encode()
        meta += b" " * (-len(meta) % 4)
        body = payload.tobytes() + poles.tobytes() + meta
        shape = (time_basis.shape[0], *space_basis.shape, *reference_space.shape, self.poles.size, self.near_lags)
        header = FILE_HEADER.pack(FILE_MAGIC, FILE_VERSION, len(meta), *shape, self.spacing, self.dt,
                                  self.reference_step, self.influence_range, self.taper, kernel_hash,
                                  file_checksum(body))
        partial = path.with_name(path.name + ".partial")
        partial.write_bytes(header + body)
        partial.replace(path)

    @classmethod
    def load(cls, path: str | Path, expected_hash: str | None = None, fast_only: bool = False) -> GreenKernel:
        """Load a kernel file; a corrupt, foreign-format or mismatched file raises KernelFileError.
        fast_only: tabulate the lags below L only (what the fast method reads)."""
        path = Path(path)
        try:
            data = path.read_bytes()
        except OSError as err:
            raise KernelFileError(f"{path}: not a readable kernel file ({err})") from None
        (m, rank, nb, half, nn, ref_rank, ref_nodes, n_poles, near), body, meta = _checked(data, str(path))
        sizes = _array_sizes(m, rank, nb, half, nn, ref_rank, ref_nodes, n_poles)
        if expected_hash is not None and meta.get("kernel_hash") != expected_hash:
            raise KernelFileError(f"{path}: kernel was built for {meta.get('kernel_hash', '?')[:12]}, "
                                  f"expected {expected_hash[:12]} (other track or settings)")
        words = np.frombuffer(body, dtype="<f4", count=sum(sizes[:5]))
        shapes = ((m, rank), (rank, nb, half, nn), (m, ref_rank), (ref_rank, ref_nodes), (nb, nn, nn, n_poles, 2))
        bounds = np.cumsum((0,) + sizes[:5])
        arrays = {name: words[a:b].reshape(shape)
                  for name, a, b, shape in zip(STORED + ("residues",), bounds, bounds[1:], shapes)}
        if fast_only:
            for name in ("time_basis", "reference_time"):
                arrays[name] = arrays[name][:near]
        support, reference = expand_arrays(arrays)
        residues = arrays["residues"].astype(float)
        poles = np.frombuffer(body, dtype="<f8", count=2 * n_poles, offset=4 * bounds[-1]).reshape(-1, 2)
        return cls(spacing=meta["spacing"], dt=meta["dt"], support=support, reference=reference,
                   reference_step=meta["reference_step"], metadata=meta, poles=from_pairs(poles),
                   residues=from_pairs(residues), near_lags=int(near), n_lags=int(m))


def read_metadata(data: bytes, name: str = "kernel file") -> dict:
    """The JSON metadata of a kernel file's bytes (its settings, accuracy, far field, ...), checked as
    :meth:`GreenKernel.load` checks the file; KernelFileError names ``name`` if the bytes are not a kernel."""
    return _checked(data, name)[2]


def _array_sizes(m: int, rank: int, nb: int, half: int, nn: int, ref_rank: int, ref_nodes: int,
                 n_poles: int) -> tuple[int, ...]:
    """32-bit words of the stored arrays, in file order (the poles last: 4 words each)."""
    return (m * rank, rank * nb * half * nn, m * ref_rank, ref_rank * ref_nodes, nb * nn * nn * n_poles * 2,
            4 * n_poles)


def _checked(data: bytes, name: str) -> tuple[tuple[int, ...], bytes, dict]:
    """The header's shapes (M, rank, 2B+1, H, J+1, reference rank, Jr+1, Q, L), the body after the header and the
    metadata of a kernel file's bytes, after checking magic, version, size, checksum and format."""
    if len(data) < FILE_HEADER.size or data[:8] != FILE_MAGIC:
        raise KernelFileError(f"{name}: not a readable kernel file (bad magic or too short)")
    magic, version, meta_bytes, *shapes = FILE_HEADER.unpack(data[:FILE_HEADER.size])
    shapes, checksum = tuple(shapes[:9]), shapes[-1]
    if version != FILE_VERSION:
        raise KernelFileError(f"{name}: kernel file version {version}, this runtime reads {FILE_VERSION}")
    m, near, sizes = shapes[0], shapes[8], _array_sizes(*shapes[:8])
    body = data[FILE_HEADER.size:]
    if min(sizes) < 1 or not 1 <= near < m or len(body) != 4 * sum(sizes) + meta_bytes:
        raise KernelFileError(f"{name}: truncated or oversized kernel file")
    if file_checksum(body) != checksum:
        raise KernelFileError(f"{name}: kernel arrays do not match their checksum (corrupt file)")
    try:
        meta = json.loads(body[4 * sum(sizes):].decode())
    except (ValueError, UnicodeDecodeError):
        raise KernelFileError(f"{name}: kernel metadata unreadable") from None
    if meta.get("format_version") != FORMAT_VERSION:
        raise KernelFileError(f"{name}: kernel format {meta.get('format_version')}, this runtime reads {FORMAT_VERSION}")
    return shapes, body, meta


def file_checksum(body: bytes) -> int:
    """Sum of the 32-bit little-endian words of body times (2 i + 1), mod 2^64 (rail_kernel.c computes the same)."""
    words = np.frombuffer(body, dtype="<u4").astype(np.uint64)
    return int(np.sum(words * (2 * np.arange(words.size, dtype=np.uint64) + 1), dtype=np.uint64))


def expand_arrays(arrays: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Full support (M, 2B+1, J+1, J+1) and reference tables from the stored (compressed, half) form.

    Stored: ``time_basis`` (M, rank) and ``space_basis`` (rank, 2B+1, H, J+1) for sources p_j,
    j < H (p <= d/2); the other sources follow from the mirror g_s(p, y, n) = g_s(d - p, d - y, -n).
    The reference part is stored the same way: ``reference_time`` (M, rank), ``reference_space`` (rank, Jr+1).
    """
    time_basis, space_basis = arrays["time_basis"].astype(float), arrays["space_basis"].astype(float)
    rank, nb, half, nn = space_basis.shape
    half_table = (time_basis @ space_basis.reshape(rank, -1)).reshape(-1, nb, half, nn)
    reference_time, reference_space = arrays["reference_time"].astype(float), arrays["reference_space"].astype(float)
    lags, reference_shape = half_table.shape[0], (reference_time.shape[0], reference_space.shape[1])
    tables = np.empty(lags * nb * nn * nn + math.prod(reference_shape))  # one buffer: one gather reads both
    support = tables[: lags * nb * nn * nn].reshape(lags, nb, nn, nn)
    support[:, :, :half] = half_table
    mirrored = half_table[:, ::-1, :, ::-1]  # n -> -n, y -> d - y
    missing = nn - half
    support[:, :, half:] = mirrored[:, :, missing - 1::-1]
    reference = tables[support.size:].reshape(reference_shape)
    np.matmul(reference_time, reference_space, out=reference)
    for array in (tables, support, reference):
        array.setflags(write=False)
    return support, reference
