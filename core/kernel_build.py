"""Build (and cache) a GreenKernel from a track: receptances -> Green's functions -> compressed tables."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import asdict, replace
from pathlib import Path

import numpy as np

from .free_rail import RESPONSES, beam_on_foundation_receptance
from .green import Band, green_from_receptance, receptance_with_static
from .kernel import (SLEEPER_QUANTITIES, TIME_DERIVATIVES, GreenKernel, KernelSettings, _stencil, expand_arrays,
                     range_taper)
from .receptance import STATIC_HZ
from .supports import sleeper_quantity_factor, support_stiffness
from .track import TrackParameters

#: random receiver/source pairs (each) used to measure the kernel's interpolation accuracy
ACCURACY_SAMPLES = 24
#: decimated samples ESPRIT reads at most (the poles of a long memory come from its first part; the residues
#: are fitted over all of it): bounds the Hankel SVD
ESPRIT_SAMPLES = 1024
#: m: how far inside its bay a bay's end node reads a quantity that jumps at the sleeper there (the moment: the
#: support's point moment); the moment's slope (<= 1/2 N m/N per m statically) makes that a 1e-9 relative change
INSIDE_BAY = 1e-9
#: m: the reference part of a v or a kernel takes the near band (KernelSettings.near_band) up to NEAR_FIELD from the
#: source and blends into f_max's over as far again (a cosine in distance). A moving load's shear kink lives at the
#: source: its part of the receptance is frequency-independent up to c / (2 pi r) (c the shear wave speed, ~2 km/s:
#: 7 cm at 4.4 kHz), so f_max's band spreads its time over lags 0 .. 1 / f_max, which f_max's one-sided kernel gets
#: wrong well below f_max; farther out the near band would only add wave fronts the far field's poles cannot fit
NEAR_FIELD = 0.2
#: the top fraction of a v or a kernel's bands (f_max's and the near band) over which the receptance is tapered to 0
#: (a cosine): cut sharply, a band rings at its edge for the whole memory, which the lag derivatives amplify (a: by
#: (2 pi f)^2) beyond what the far field's poles fit (0.25: the moving load's a 31 % off with the fast method, 0.5: 5 %)
NEAR_TAPER = 0.5
#: backward differences by order: the coefficients of K_l, K_(l-1), ... and their divisor (times dt)
BACKWARD_DIFFERENCES = {2: ((3, -4, 1), 2), 3: ((11, -18, 9, -2), 6)}


def _discrete(receptance: np.ndarray, band: Band, settings: KernelSettings) -> np.ndarray:
    """Trapezoidal kernel K_l = w_l dt g(l dt) with the static tail folded into the last lag: (M, ...)."""
    lags = settings.dt * np.arange(settings.n_lags)
    weights = np.full(settings.n_lags, settings.dt)
    weights[[0, -1]] *= 0.5
    shape = (-1,) + (1,) * (receptance.ndim - 1)
    kernel = green_from_receptance(receptance, band, lags) * weights.reshape(shape)
    kernel[-1] += receptance[0].real - kernel.sum(axis=0)
    return kernel


def _compress(table: np.ndarray, tolerance: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Truncated SVD over the lag axis: (M, rank) and (rank, ...) float32, and the max error / max |table|."""
    matrix = table.reshape(table.shape[0], -1)
    u, s, vt = np.linalg.svd(matrix, full_matrices=False)
    rank = max(1, int(np.sum(s > tolerance * s[0])))
    time_basis = (u[:, :rank] * s[:rank]).astype(np.float32)
    space_basis = vt[:rank].astype(np.float32)
    error = np.max(np.abs(time_basis.astype(float) @ space_basis.astype(float) - matrix)) / np.max(np.abs(matrix))
    return time_basis, space_basis.reshape((rank,) + table.shape[1:]), float(error)


def _decimation(settings: KernelSettings) -> int:
    """Samples per ESPRIT sample: as coarse as keeps the decimated Nyquist frequency above 1.15 f_max."""
    return max(1, int(1.0 / (2.3 * settings.f_max * settings.dt)))


def _esprit_poles(functions: np.ndarray, modes: int, decimation: int) -> np.ndarray:
    """Common poles (per kernel dt) of the columns of functions (lags, k): ESPRIT on their stacked Hankel
    matrices, decimated; the upper half-plane and real ones (the others are their conjugates)."""
    samples = functions[::decimation]
    rows = samples.shape[0] // 2
    hankel = np.hstack([np.lib.stride_tricks.sliding_window_view(column, rows).T for column in samples.T])
    subspace = np.linalg.svd(hankel, full_matrices=False)[0][:, :modes]
    shift = np.linalg.lstsq(subspace[:-1], subspace[1:], rcond=None)[0]
    poles = np.linalg.eigvals(shift).astype(complex) ** (1.0 / decimation)
    poles = poles[poles.imag >= 0]
    return np.where(np.abs(poles) < 1, poles, poles / np.abs(poles) ** 2)  # reflect any unstable one inside


def _residues(functions: np.ndarray, totals: np.ndarray, poles: np.ndarray) -> np.ndarray:
    """Complex a (Q, k) with Re sum_q a_q lambda_q^l ~ functions[l] (least squares) and sum over l = 0..inf
    of it = totals exactly (the static flexibility)."""
    lags = np.arange(functions.shape[0])[:, None]
    powers = poles[None, :] ** lags
    design = np.hstack([powers.real, -powers.imag])
    geometric = 1.0 / (1.0 - poles)
    constraint = np.concatenate([geometric.real, -geometric.imag])[None, :]
    gram = np.block([[design.T @ design, constraint.T], [constraint, np.zeros((1, 1))]])
    solution = np.linalg.lstsq(gram, np.vstack([design.T @ functions, totals[None, :]]), rcond=None)[0][:-1]
    return solution[: poles.size] + 1j * solution[poles.size:]


def _node_pair_bases(arrays: dict[str, np.ndarray], spacing: float, reference_step: float) -> np.ndarray:
    """The space bases of support and reference part on node pairs: (rank + reference rank, 2B+1, J+1, J+1)."""
    rank, ref_rank = arrays["space_basis"].shape[0], arrays["reference_space"].shape[0]
    support, reference = expand_arrays({"time_basis": np.eye(rank), "space_basis": arrays["space_basis"],
                                        "reference_time": np.eye(ref_rank),
                                        "reference_space": arrays["reference_space"]})
    nb, nn = support.shape[1], support.shape[2]
    offsets = np.arange(nb) - (nb - 1) // 2
    nodes = np.arange(nn) * spacing / (nn - 1)
    distance = np.abs(offsets[:, None, None] * spacing + nodes[None, None, :] - nodes[None, :, None])
    first, weights = _stencil(distance / reference_step, reference.shape[1] - 1)
    windows = reference[:, first[..., None] + np.arange(4)]  # (ref rank, nb, nn, nn, 4)
    inside = distance <= (reference.shape[1] - 1) * reference_step
    return np.concatenate([support, np.where(inside, np.einsum("k...c,...c->k...", windows, weights), 0.0)])


def fit_far_field(arrays: dict[str, np.ndarray], settings: KernelSettings, spacing: float
                  ) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Poles (Q,), residues (2B+1, J+1, J+1, Q) of the far field (lags >= near_lags) and the fit's accuracy."""
    functions = np.hstack([arrays["time_basis"], arrays["reference_time"]]).astype(float)
    near, m = settings.near_lags, settings.n_lags
    fitted, totals = functions[near: m - 1], functions[near:].sum(axis=0)  # the last lag holds the static tail
    decimation = _decimation(settings)
    poles = _esprit_poles(fitted[: ESPRIT_SAMPLES * decimation], settings.fit_modes, decimation)
    coefficients = _residues(fitted, totals, poles)
    bases = _node_pair_bases(arrays, spacing, settings.reference_step)
    nb, nn = bases.shape[1], bases.shape[2]
    distance = np.abs((np.arange(nb) - (nb - 1) // 2)[:, None, None] * spacing
                      + (np.arange(nn)[None, None, :] - np.arange(nn)[None, :, None]) * spacing / (nn - 1))
    residues = np.einsum("qk,knpy->npyq", coefficients, bases)
    residues *= range_taper(distance, settings.influence_range, settings.taper)[..., None]
    powers = poles[None, :] ** np.arange(fitted.shape[0])[:, None]
    error = ((powers.real @ coefficients.real - powers.imag @ coefficients.imag) - fitted) @ bases.reshape(
        bases.shape[0], -1)
    peak = np.max(np.abs(functions[: m - 1] @ bases.reshape(bases.shape[0], -1)))
    return poles, residues, {"poles": int(poles.size), "max_abs_pole": float(np.max(np.abs(poles))),
                             "max_error_over_peak": float(np.max(np.abs(error)) / peak)}


def quantity_response(quantity: str) -> str:
    """The receptance a kernel of `quantity` tabulates (free_rail.RESPONSES): its own for the moment M, the
    displacement's for the others."""
    return quantity if quantity in RESPONSES else "w"


def quantity_parts(track: TrackParameters, quantity: str, f_hz: np.ndarray) -> tuple[np.ndarray, float, str | None]:
    """(R, c, base): a `quantity` kernel (kernel.KERNEL_QUANTITIES) is that of its receptance (quantity_response)
    times R(f) (nf,), plus c times the `base` quantity's: for v and a its lag derivative (:func:`_lag_derivative`),
    for Q_pad the v kernel itself (its pad damper on the rail's velocity). The time derivative of a moving load's
    response is the discrete kernel's lag derivative, not the band-limited j omega H: that misses the band-limited
    g(x, xi, 0) F(t) term, which carries the kink of the response as a load passes the receiver (the rail's shear slope
    jump under it; for Q_pad the pad damper's jump c_pad v F / (kappa G A))."""
    omega = 2 * np.pi * np.asarray(f_hz, dtype=float)
    if quantity == "Q_pad":  # K_vv = j omega c_pad + a bounded remainder
        return sleeper_quantity_factor(track, quantity, omega) - 1j * omega * track.c_rz, track.c_rz, "v"
    if quantity in SLEEPER_QUANTITIES:
        return sleeper_quantity_factor(track, quantity, omega), 0.0, None
    one, zero = np.ones_like(omega, complex), np.zeros_like(omega, complex)
    return {"w": (one, 0.0, None), "M": (one, 0.0, None), "v": (zero, 1.0, "w"), "a": (zero, 1.0, "v")}[quantity]


def _lag_derivative(table: np.ndarray, dt: float, order: int) -> np.ndarray:
    """d/dt of a discrete kernel (M, ...) along its lags: the backward difference of `order` (BACKWARD_DIFFERENCES;
    2: (3 K_l - 4 K_(l-1) + K_(l-2)) / (2 dt)) with nothing before lag 0, i.e. what differencing the response's samples
    gives; the last lag takes what makes the static sum 0 (a load standing for ever moves nothing). Its gain at
    frequency f is 1 + (2 pi f dt)^2 / 3 for order 2 (3.3 % at 2 kHz and 25 us), 1 + O((2 pi f dt)^3) for order 3."""
    coefficients, divisor = BACKWARD_DIFFERENCES[order]
    padded = np.concatenate([np.zeros((order,) + table.shape[1:]), table])
    m = table.shape[0]
    derivative = sum(c * padded[order - k: order - k + m] for k, c in enumerate(coefficients)) / (divisor * dt)
    derivative[-1] -= derivative.sum(axis=0)
    return derivative


def quantity_table(track: TrackParameters, quantity: str, receptance: np.ndarray, band: Band,
                   settings: KernelSettings) -> np.ndarray:
    """The discrete kernel (M, ...) of `quantity` from its receptance (nf, ...) on the band's grid; for the rail's v and
    a (TIME_DERIVATIVES) the band's top NEAR_TAPER tapered to 0 (a cosine)."""
    if quantity in TIME_DERIVATIVES:
        top = np.clip((band.frequencies / band.f_max - 1) / NEAR_TAPER + 1, 0, 1)
        receptance = receptance * (0.5 * (1 + np.cos(np.pi * top))).reshape((-1,) + (1,) * (receptance.ndim - 1))
    return _quantity_table(track, quantity, receptance, band, settings)


def _quantity_table(track: TrackParameters, quantity: str, receptance: np.ndarray, band: Band,
                    settings: KernelSettings) -> np.ndarray:
    """:func:`quantity_table` without the taper."""
    factor, coefficient, base = quantity_parts(track, quantity, band.frequencies)
    shape = (-1,) + (1,) * (receptance.ndim - 1)
    table = _discrete(receptance * factor.reshape(shape), band, settings)
    if quantity in TIME_DERIVATIVES:
        table += coefficient * _lag_derivative(_quantity_table(track, base, receptance, band, settings), settings.dt, 3)
    elif base is not None:  # Q_pad's damper: the v kernel as it is (its band's top tapered as v's)
        table += coefficient * quantity_table(track, base, receptance, band, settings)
    return table


def _reference_over(track: TrackParameters, settings: KernelSettings, band: Band, distance: np.ndarray) -> np.ndarray:
    """The reference part's discrete kernel (M, *distance.shape) over `band` at distances (m) from the source."""
    omega, foundation = _reference_foundation(track, band.frequencies)
    receptance = beam_on_foundation_receptance(track, distance.ravel(), omega, foundation,
                                               quantity_response(settings.quantity))
    return quantity_table(track, settings.quantity, receptance, band, settings).reshape((-1,) + distance.shape)


def near_field_correction(track: TrackParameters, settings: KernelSettings, distance: np.ndarray) -> np.ndarray:
    """What the near band (settings.near_band) adds to the reference part of a v or an a kernel at distances (m) from
    the source: the near band's table minus f_max's, times 1 up to NEAR_FIELD, blended out by 2 NEAR_FIELD; for Q_pad
    its damper's, c_pad times v's; (M, *distance.shape), zeros for the other quantities."""
    _, coefficient, base = quantity_parts(track, settings.quantity, np.zeros(0))
    if base is not None and settings.quantity not in TIME_DERIVATIVES:  # Q_pad: its damper's, c times its base's
        return coefficient * near_field_correction(track, replace(settings, quantity=base), distance)
    distance = np.abs(np.asarray(distance, float))
    correction = np.zeros((settings.n_lags,) + distance.shape)
    blend = 0.5 * (1 + np.cos(np.pi * np.clip(distance / NEAR_FIELD - 1, 0, 1)))
    near = blend > 0
    if settings.near_band is None or settings.near_band == settings.f_max or not near.any():
        return correction
    bands = Band(settings.near_band, settings.df), Band(settings.f_max, settings.df)
    wide, narrow = (_reference_over(track, settings, band, distance[near]) for band in bands)
    correction[:, near] = blend[near] * (wide - narrow)
    return correction


def _table_receivers(offsets: np.ndarray, nodes: np.ndarray, d: float, quantity: str) -> np.ndarray:
    """The receivers of the support table, (bays * nodes,) m: each bay's nodes from its left sleeper to its right one.
    A sleeper is both bays' end, and which bay the receptance reads there is up to rounding; the moment jumps at a
    sleeper, so for it the end nodes move INSIDE_BAY into their own bay."""
    local = nodes.copy()
    if quantity_response(quantity) == "M":
        local[[0, -1]] += [INSIDE_BAY, -INSIDE_BAY]
    return ((offsets[:, None] - 0.5) * d + local[None, :]).ravel()


def _reference_foundation(track: TrackParameters, f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    omega = 2 * np.pi * np.where(f == 0, STATIC_HZ, f)
    return omega, support_stiffness(track, omega)[:, 1, 1] / track.d


def build_kernel(track: TrackParameters, settings: KernelSettings = KernelSettings(),
                 progress: bool = False) -> tuple[GreenKernel, dict[str, np.ndarray]]:
    """Tabulate the kernel of ``track``; returns the runtime kernel and its storable (compressed) arrays."""
    from tqdm import tqdm

    d = track.d
    intervals = max(4, math.ceil(d / settings.grid_step))
    intervals += intervals % 2  # odd node count: d/2 is a node, the mirror maps nodes onto nodes
    nodes = np.linspace(0.0, d, intervals + 1)
    half = intervals // 2 + 1
    bays = math.ceil(settings.influence_range / d) + 1  # every pair with |x - xi| <= range is covered
    offsets = np.arange(-bays, bays + 1)
    receivers = _table_receivers(offsets, nodes, d, settings.quantity)
    sources = -0.5 * d + nodes[:half]
    band = Band(settings.f_max, settings.df)
    f = band.frequencies
    omega, foundation = _reference_foundation(track, f)
    response = quantity_response(settings.quantity)
    r_nodes = settings.reference_step * np.arange(math.ceil((bays + 1) * d / settings.reference_step) + 1)
    started = time.perf_counter()
    bar = tqdm(total=6, desc="kernel", unit="stage", disable=not progress)

    full = receptance_with_static(track, receivers, sources, f, response=response)
    bar.update()
    pair_distance = np.abs(receivers[:, None] - sources[None, :]).ravel()
    reference_pairs = beam_on_foundation_receptance(track, pair_distance, omega, foundation, response).reshape(
        full.shape)
    support = quantity_table(track, settings.quantity, full - reference_pairs, band, settings)
    support = support.reshape(settings.n_lags, offsets.size, nodes.size, half).transpose(0, 1, 3, 2)
    bar.update()
    reference = _reference_over(track, settings, band, r_nodes) + near_field_correction(track, settings, r_nodes)
    bar.update()
    time_basis, space_basis, svd_error = _compress(support, settings.svd_tolerance)
    reference_time, reference_space, reference_error = _compress(reference, settings.svd_tolerance)
    bar.update()
    arrays = {"time_basis": time_basis, "space_basis": space_basis,
              "reference_time": reference_time, "reference_space": reference_space}
    poles, residues, far_accuracy = fit_far_field(arrays, settings, d)
    bar.update()
    meta = {
        "track_hash": track.content_hash(), "kernel_hash": settings.content_hash(track.content_hash()),
        "settings": asdict(settings), "spacing": d, "dt": settings.dt, "reference_step": settings.reference_step,
        "bays": bays, "nodes": int(nodes.size), "svd_rank": int(time_basis.shape[1]), "svd_error": svd_error,
        "reference_svd_rank": int(reference_time.shape[1]), "reference_svd_error": reference_error,
        "far_field": far_accuracy,
        "track": track.to_dict(), "railgreen_version": __import__("railgreen").__version__,
    }
    table, ref = expand_arrays(arrays)
    kernel = GreenKernel(spacing=d, dt=settings.dt, support=table, reference=ref,
                         reference_step=settings.reference_step, metadata=meta, poles=poles,
                         residues=residues, near_lags=settings.near_lags, n_lags=settings.n_lags)
    meta["accuracy"] = measure_accuracy(kernel, track, settings)
    meta["peak_at_range_over_peak"] = _peak_at_range(kernel, track, settings)
    meta["build_seconds"] = time.perf_counter() - started
    meta["stored_bytes"] = int(sum(a.nbytes for a in arrays.values()) + 8 * residues.size + 16 * poles.size)
    bar.update()
    bar.close()
    return kernel, arrays


def _peak_at_range(kernel: GreenKernel, track: TrackParameters, settings: KernelSettings) -> float:
    """max |K| where the range taper begins over the peak: what tapering and dropping the rest leave out."""
    sources = np.linspace(-track.d / 2, track.d / 2, 9)
    edge = settings.influence_range - settings.taper
    lags = np.arange(settings.n_lags - 1)[:, None]
    at_edge = np.abs(kernel.evaluate(np.concatenate([sources + edge, sources - edge])[None, :],
                                     np.concatenate([sources, sources])[None, :], lags))
    peak = np.abs(kernel.evaluate(sources[None, :], sources[None, :], lags)).max()
    return float(at_edge.max() / peak)


def measure_accuracy(kernel: GreenKernel, track: TrackParameters, settings: KernelSettings,
                     seed: int = 1) -> dict[str, float]:
    """Interpolated kernel vs direct evaluation (both tapered) at random off-grid pairs: max error / peak |g|."""
    rng = np.random.default_rng(seed)
    d = track.d
    sources = rng.uniform(-1.5 * d, 1.5 * d, ACCURACY_SAMPLES)
    receivers = rng.uniform(-settings.influence_range + 1.5 * d, settings.influence_range - 1.5 * d, ACCURACY_SAMPLES)
    receivers[:4] = sources[:4] + rng.uniform(-0.02, 0.02, 4)  # near the x = xi kink
    band = Band(settings.f_max, settings.df)
    direct = quantity_table(track, settings.quantity,
                            receptance_with_static(track, receivers, sources, band.frequencies,
                                                   response=quantity_response(settings.quantity)), band, settings)
    direct += near_field_correction(track, settings, receivers[:, None] - sources[None, :])
    direct *= range_taper(np.abs(receivers[:, None] - sources[None, :]), settings.influence_range, settings.taper)
    lags = np.arange(settings.n_lags)[:, None, None]
    table = kernel.evaluate(receivers[None, :, None], sources[None, None, :], lags)
    interior = slice(0, settings.n_lags - 1)
    peak = np.max(np.abs(direct[interior]))
    return {
        "max_error_over_peak": float(np.max(np.abs(table[interior] - direct[interior])) / peak),
        "static_error_over_static_peak": float(np.max(np.abs(table.sum(0) - direct.sum(0)))
                                               / np.max(np.abs(direct.sum(0)))),
        "pairs": int(ACCURACY_SAMPLES**2),
    }


@contextmanager
def _exclusive(lock: Path) -> Iterator[None]:
    """Hold an exclusive lock on the file `lock` (POSIX flock; on Windows msvcrt's lock of its first byte)."""
    lock.parent.mkdir(parents=True, exist_ok=True)
    with open(lock, "a+b") as handle:
        if os.name == "nt":
            import msvcrt
            msvcrt.locking(handle.fileno(), msvcrt.LK_LOCK, 1)
        else:
            import fcntl
            fcntl.flock(handle.fileno(), fcntl.LOCK_EX)
        yield  # released when the file closes


def cached_kernel(track: TrackParameters, settings: KernelSettings, cache_dir: Path,
                  progress: bool = False) -> tuple[GreenKernel, Path]:
    """The kernel from ``cache_dir/<kernel hash>.bin``, built and stored there if missing or unreadable. Processes
    asking for one kernel at once (parallel test workers, two builds) build it once: the others wait for it."""
    key = settings.content_hash(track.content_hash())
    path = Path(cache_dir) / f"{key}.bin"
    with _exclusive(path.with_name(f"{key}.lock")):
        if path.exists():
            try:
                return GreenKernel.load(path, expected_hash=key), path
            except ValueError:
                path.unlink()  # corrupt or foreign: rebuild
        kernel, arrays = build_kernel(track, settings, progress)
        kernel.save(path, arrays)
        return GreenKernel.load(path, expected_hash=key), path
