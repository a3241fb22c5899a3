"""The far field of the fast method: the history older than the near lags as decaying pole states (numpy only).

From lag L on the kernel between track-fixed nodes is Re sum_q C_q(n, p, y) lambda_q^(l - L) (kernel.py),
so the far-field displacement at a receiver node y of bay b_r, from the samples (force f_k at source
position xi_k, stream lag l_k >= L) of one source, is

    E_q(y) = sum_k lambda_q^(l_k - L) sum_a w_a(xi_k) C_q(b_r - b_k, p_k + a, y) f_k,   w = Re sum_q E_q.

Two kinds of state, per source (contact):

* ``state`` (bay slot, node p, q): the samples' node loads s = sum_k lambda_q^(l_k - L) w_a f_k on the
  track-fixed source nodes of the bays the source has visited, kept lazily as s * ``scale`` with
  scale_q = lambda_q^-(steps since it was last 1), so a step touches only the 4 nodes it loads; bays
  live in a ring of :attr:`FarField.bay_slots` slots (the bay of a slot is its ``tag``), so a source
  keeps the history of the last bay_slots / 2 bays or more behind it (>= twice the influence range);
* ``cache`` (receiver, slot, q): E_q at the receiver nodes of :data:`CACHE_SLOTS` slots, summed over the
  sources the receiver sees (all of them with cross coupling; else a contact sees its own, an observer all),
  keyed by bay * (J + 1) + y (slot = key mod CACHE_SLOTS, so any 8 consecutive nodes fit); a new key is
  filled from ``state`` (sum over the sources and bays in range), then updated with every batch absorbed.

Both hold the far field at its own time: the stream moves it on every FAR_BATCH samples and hands it the
samples that crossed lag L meanwhile, all sources' together (:meth:`FarField.absorb`: their loads summed on the
nodes they touch, so a held node takes a batch once, not every sample); the receivers read it ``later`` samples
on (:meth:`FarField.values`). The runtime's twin is rail_far.c; both follow this arithmetic (the order of some
sums differs, so they agree to rounding).
"""

from __future__ import annotations

import math

import numpy as np

from .kernel import FAR_POWERS, GreenKernel, Stencils, complex_pairs, from_pairs

CACHE_SLOTS = 8  # receiver nodes whose E is kept per receiver: a stencil now and one sample ahead
HELD_BEHIND, HELD_AHEAD = 2, 5  # keys kept around a stencil's first key k0: k0 - 2 .. k0 + 5 (others dropped)
EMPTY = -(2.0**62)  # tag / key of an unused slot (exact in float64: states serialise as float64)
LARGEST_SCALE = 1e100  # past this |scale| the lazy states are rescaled to scale 1


def bay_slots(kernel: GreenKernel) -> int:
    """Bay slots per source: the power of two >= 2 (2B + 1), B the kernel's bays."""
    return 1 << (2 * kernel.residues.shape[0] - 1).bit_length()


class FarField:
    """Pole states of the samples older than the near lags, for S sources and R receivers (see module doc): the
    first S receivers are the contacts, which see only their own source without cross coupling."""

    def __init__(self, kernel: GreenKernel, sources: int, receivers: int, cross_coupling: bool = True) -> None:
        self.kernel, self.sources, self.receivers = kernel, int(sources), int(receivers)
        rows = np.arange(self.receivers)[:, None]
        #: (R, S): whether a receiver's far field counts a source's samples
        self.seen = cross_coupling | (rows >= self.sources) | (rows == np.arange(self.sources)[None, :])
        self.poles, self.residues = kernel.poles, kernel.residues
        self.nodes = self.residues.shape[1]
        self.bays = (self.residues.shape[0] - 1) // 2
        self.bay_slots = bay_slots(kernel)
        self._growth = float(np.log(np.max(1.0 / np.abs(self.poles) ** 2))) + 1e-12  # >= log |scale|^2 growth/sample
        self._decay_memo: tuple[float, np.ndarray] | None = None  # (samples, lambda^samples) of the last decay
        #: lambda^k for k = -1 .. FAR_POWERS (row k + 1): decays, pole weights, the far field seen k samples later
        self._powers = kernel.far_powers()
        #: Re(E lambda^k) = (re, im) of E . row k + 1 (the far field read k samples later)
        self._real_parts = complex_pairs(self._powers.conj()).reshape(FAR_POWERS + 2, -1)
        self._slots_memo: tuple[tuple, tuple] = ((), ())  # (first keys, their (rows, cache slots)) of values
        self.reset()

    def reset(self) -> None:
        """No history: all states zero, all slots empty."""
        q = self.poles.size
        self.tags = np.full((self.sources, self.bay_slots), EMPTY)
        self.state = np.zeros((self.sources, self.bay_slots, self.nodes, q), complex)
        self.scale = np.ones(q, complex)
        self.keys = np.full((self.receivers, CACHE_SLOTS), EMPTY)
        self.cache = np.zeros((self.receivers, CACHE_SLOTS, q), complex)
        self._forget_derived()

    def _forget_derived(self) -> None:
        """After a reset or load: forget what was derived from the keys (the rows filled) and bound |scale|^2
        anew."""
        self._filled: list[int | None] = [None] * self.receivers  # per cache row: the first key it was filled for
        self._scale_bound = float(np.max(self.scale.real**2 + self.scale.imag**2))  # >= every |scale_q|^2

    # ---- time -------------------------------------------------------------------------------------
    def decay(self, samples: float) -> None:
        """Move time on by `samples` kernel steps (a whole number >= 1, any size)."""
        if self._decay_memo is None or self._decay_memo[0] != samples:
            tabled = self.powers(np.array([samples]))  # (a batch: the table's lambda^k, as the native runtime's)
            self._decay_memo = (samples, self.poles ** samples if tabled is None else tabled[0])
        factor = self._decay_memo[1]
        self.cache *= factor  # (empty slots hold zeros)
        with np.errstate(divide="ignore", invalid="ignore"):  # a factor that underflowed to 0: the rescale below
            scale = self.scale / factor
        bound = self._scale_bound * math.exp(min(samples * self._growth, 700.0))  # check |scale|^2 once it may be large
        if bound <= LARGEST_SCALE**2 or np.all(scale.real**2 + scale.imag**2 <= LARGEST_SCALE**2):  # NaN: false
            self.scale = scale
            self._scale_bound = bound if bound <= LARGEST_SCALE**2 else float(np.max(scale.real**2 + scale.imag**2))
        else:
            self.state *= factor / self.scale
            self.scale = np.ones_like(self.scale)
            self._scale_bound = 1.0

    def absorb(self, sources: list[int], bay: list[int], first: list[int], amounts: np.ndarray,
               weights: np.ndarray) -> None:
        """Add samples, oldest first per source: source index, their stencils' bay and first node, amounts (k, 4)
        (force times stencil weights, N), pole weights (k, Q) lambda^(lag - L) at the far field's time.

        Their loads are summed on the nodes they touch and go into the states and the caches once. Where two of
        the bays share a bay slot (bays bay_slots or more apart), they go in as the native runtime takes them:
        the consecutive samples of one source, a batch ending early where a sample's bay takes over a bay slot
        the batch has loaded (that slot's older loads are lost after it)."""
        sources, bay, first = (np.asarray(a, np.int64) for a in (sources, bay, first))
        if bay.size == 0:
            return
        if np.ptp(bay) < self.bay_slots:  # no bay slot changes hands within the samples
            self._absorb_batch(sources, bay, first, amounts, weights)
            return
        start = 0
        for end in range(1, sources.size + 1):
            if end == sources.size or sources[end] != sources[start] or self._takes_over(sources[end],
                                                                                         bay[start: end + 1]):
                self._absorb_batch(sources[start:end], bay[start:end], first[start:end], amounts[start:end],
                                   weights[start:end])
                start = end

    def _takes_over(self, source: int, bay: np.ndarray) -> bool:
        """Whether the last sample's bay takes over a bay slot that the others (the same source's) load."""
        slot = bay[-1] % self.bay_slots
        return self.tags[source, slot] != bay[-1] and bool(np.any(bay[:-1] % self.bay_slots == slot))

    def _absorb_batch(self, sources: np.ndarray, bay: np.ndarray, first: np.ndarray, amounts: np.ndarray,
                      weights: np.ndarray) -> None:
        """Samples whose bays claim distinct bay slots per source: the slots claimed, the loads on the touched
        (source, slot, node) entries into the states (times the scale) and into the held caches of the receivers
        that see their sources."""
        slots = bay % self.bay_slots
        if np.any(self.tags[sources, slots] != bay):  # a bay enters a slot (rare): claimed in order
            for source, slot, b in zip(sources.tolist(), slots.tolist(), bay.tolist()):
                if self.tags[source, slot] != b:
                    self.tags[source, slot] = b
                    self.state[source, slot] = 0.0
        per_source = self.bay_slots * self.nodes
        corner = (sources * self.bay_slots + slots) * self.nodes + first  # (k,): flat state index of node p0
        groups = np.flatnonzero(np.concatenate([[True], corner[1:] != corner[:-1]]))  # consecutive, one stencil
        grouped = np.add.reduceat(amounts[:, :, None] * weights[:, None, :], groups, axis=0)  # (G, 4, Q)
        touched, index = np.unique(corner[groups][:, None] + np.arange(4), return_inverse=True)
        loads = np.zeros((touched.size, self.poles.size), complex)
        np.add.at(loads, index.ravel(), grouped.reshape(-1, self.poles.size))
        self.state.reshape(-1, self.poles.size)[touched] += loads * self.scale
        source, slot_node = np.divmod(touched, per_source)
        receiver_bay = np.floor_divide(self.keys, self.nodes)  # (R, slots)
        offset = receiver_bay[..., None] - self.tags[source, slot_node // self.nodes]  # (R, slots, E)
        live = (self.keys != EMPTY)[..., None] & (np.abs(offset) <= self.bays) & self.seen[:, None, source]
        node = (self.keys - receiver_bay * self.nodes).astype(np.int64)
        residues = self.residues[np.where(live, offset + self.bays, 0).astype(np.int64), slot_node % self.nodes,
                                 node[..., None]]  # (R, slots, E, Q)
        self.cache += np.einsum("rse,rseq,eq->rsq", live, residues, loads)

    def powers(self, exponents: np.ndarray) -> np.ndarray | None:
        """lambda^k (len, Q) from the table if every exponent is a whole number in -1 .. FAR_POWERS, else None."""
        if exponents.size and -1 <= exponents.min() and exponents.max() <= FAR_POWERS:
            whole = exponents.astype(np.int64)
            if np.array_equal(whole, exponents):
                return self._powers[whole + 1]
        return None

    # ---- values -----------------------------------------------------------------------------------
    def values(self, stencils: Stencils, later: int = 0,
               leaving: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Far-field w (m) from the sources they see at the receivers of the first cache rows, their stencils
        given, `later` samples after the far field's time (-1 .. FAR_BATCH) with no sample entering: Re sum_q
        E lambda^later, (receivers,); with `leaving` (positions, forces per source: samples at lag L at the far
        field's time), before those entered: (E - their share) lambda^later.
        """
        n = len(stencils.bay)
        firsts = tuple(bay * self.nodes + first for bay, first in zip(stencils.bay, stencils.first))
        for row, key in enumerate(firsts):
            if self._filled[row] != key:
                self._fill(row, key)
        if self._slots_memo[0] != firsts:  # the cache slots of the receivers' stencils (they move slowly)
            self._slots_memo = (firsts, (np.arange(n)[:, None], np.add.outer(firsts, np.arange(4)) % CACHE_SLOTS))
        rows, slots = self._slots_memo[1]
        real_parts = self._real_parts[later + 1]
        nodes = np.matmul(self.cache[:n].view(np.float64), real_parts)[rows, slots]  # Re E lambda^later: (R, 4 y)
        w = np.add.reduce(nodes * stencils.weights, axis=1)
        if leaving is not None:
            share = self._share(np.array(stencils.bay), np.array(stencils.first), *leaving)
            w -= np.einsum("ra,rs,rsaq->rq", stencils.weights, self.seen[:n], share).view(np.float64) @ real_parts
        return w

    def direct(self, receivers: np.ndarray, positions: np.ndarray, forces: np.ndarray,
               weights: np.ndarray) -> np.ndarray:
        """Re sum_k sum_q weight_kq C_q(receiver, source_k) F_k for samples not in the states: (R, S) m.

        positions, forces: (S, k) per source; weights: (k, Q) (lambda^(lag - L) or sums of them)."""
        bay, first, stencil = self.kernel.source_stencil(np.asarray(receivers, float))
        columns = self.residues[:, :, first[:, None] + np.arange(4)]  # (nb, p, R, 4 y, Q)
        receiver_residues = np.einsum("npryq,ry->rnpq", columns, stencil)  # (R, nb, nn, Q)
        source_bay, source_first, source_stencil = self.kernel.source_stencil(positions)  # (S, k)
        offset = bay[:, None, None] - source_bay[None]  # (R, S, k)
        inside = np.abs(offset) <= self.bays
        rows = np.arange(bay.size)[:, None, None, None]
        blocks = receiver_residues[rows, np.clip(offset, -self.bays, self.bays)[..., None] + self.bays,
                                   source_first[None, :, :, None] + np.arange(4)]  # (R, S, k, 4, Q)
        amounts = source_stencil * forces[..., None]  # (S, k, 4)
        per_sample = np.einsum("rskaq,ska,kq->rsk", blocks, amounts, weights).real
        return np.where(inside, per_sample, 0.0).sum(axis=2)

    def _share(self, bay: np.ndarray, first: np.ndarray, positions: np.ndarray, forces: np.ndarray) -> np.ndarray:
        """E at the receiver stencils (R, 4 nodes) of one sample per source at far lag L: (R, S, 4, Q)."""
        source_bay, source_first, stencil = self.kernel.source_stencil(np.asarray(positions, float))
        offset = bay[:, None] - source_bay[None, :]
        inside = np.abs(offset) <= self.bays
        blocks = self.residues[np.clip(offset, -self.bays, self.bays)[:, :, None, None] + self.bays,
                               (source_first[:, None] + np.arange(4))[None, :, :, None],
                               (first[:, None] + np.arange(4))[:, None, None, :]]  # (R, S, 4 p, 4 y, Q)
        share = np.einsum("sp,rspyq->rsyq", stencil * np.asarray(forces, float)[:, None], blocks)
        return np.where(inside[:, :, None, None], share, 0.0)

    def _fill(self, row: int, first: int) -> None:
        """Compute E for the cache keys first .. first + 3 of a row that are not held yet (from the source states)
        and drop the held keys far from them (a moving receiver leaves its old nodes: no more updates for them)."""
        held = self.keys[row]  # (slots,), a view
        far = (held != EMPTY) & ((held < first - HELD_BEHIND) | (held > first + HELD_AHEAD))
        if far.any():
            held[far] = EMPTY
            self.cache[row][far] = 0.0
        keys = first + np.arange(4)
        slots = keys % CACHE_SLOTS
        for a in np.flatnonzero(held[slots] != keys):
            held[slots[a]] = keys[a]
            self.cache[row, slots[a]] = self._node_value(row, int(keys[a]))
        self._filled[row] = first

    def _node_value(self, row: int, key: int) -> np.ndarray:
        """E (Q,) at one receiver node (key) of a row, from the states of the sources it sees."""
        receiver_bay, node = divmod(key, self.nodes)
        offset = receiver_bay - self.tags  # (S, bay slots)
        live = (self.tags != EMPTY) & (np.abs(offset) <= self.bays) & self.seen[row][:, None]
        blocks = self.residues[offset[live].astype(np.int64) + self.bays, :, node]  # (source bays, p, Q)
        return np.einsum("bpq,bpq->q", blocks, self.state[live]) / self.scale

    # ---- state ------------------------------------------------------------------------------------
    def arrays(self) -> list[np.ndarray]:
        """The state as float64 arrays in the serialised order (complex as re, im pairs)."""
        return [self.tags, complex_pairs(self.state), complex_pairs(self.scale), self.keys,
                complex_pairs(self.cache)]

    def load(self, values: np.ndarray) -> None:
        """Take the state from the concatenated :meth:`arrays` (the layout of :meth:`size`)."""
        parts, start = [], 0
        for template in self.arrays():
            parts.append(values[start: start + template.size].reshape(template.shape))
            start += template.size
        self.tags, state, scale, self.keys, cache = (p.copy() for p in parts)
        self.state, self.scale, self.cache = from_pairs(state), from_pairs(scale), from_pairs(cache)
        self._forget_derived()

    def size(self) -> int:
        """float64 values in :meth:`arrays`."""
        return sum(a.size for a in self.arrays())
