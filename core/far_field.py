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
  filled from ``state`` (sum over the sources and bays in range), then updated with every sample absorbed.

The runtime's twin is the far-field part of rail_stream.c; both follow this arithmetic in this order.
"""

from __future__ import annotations

import math

import numpy as np

from .kernel import GreenKernel, Stencils, complex_pairs, from_pairs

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
        self._rows_seeing = [slice(None) if self.seen[:, s].all() else np.flatnonzero(self.seen[:, s])
                             for s in range(self.sources)]
        self.poles, self.residues = kernel.poles, kernel.residues
        self.nodes = self.residues.shape[1]
        self.bays = (self.residues.shape[0] - 1) // 2
        self.bay_slots = bay_slots(kernel)
        #: residue rows [(n + B) (J+1) + p] (J+1) + y of Q complex values as 2Q floats (re, im), then a zero row
        rows = np.ascontiguousarray(self.residues).reshape(-1, self.poles.size)
        self._residue_rows = np.concatenate([rows, np.zeros((1, self.poles.size))]).view(np.float64)
        self._growth = float(np.log(np.max(1.0 / np.abs(self.poles) ** 2))) + 1e-12  # >= log |scale|^2 growth/sample
        self._decay_memo: tuple[float, np.ndarray] | None = None  # (samples, lambda^samples) of the last decay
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
        """After a reset or load: forget what was derived from the keys (the rows filled, the residue rows of
        the last batch) and bound |scale|^2 anew."""
        self._filled: list[int | None] = [None] * self.receivers  # per cache row: the first key it was filled for
        self._rows_memo: tuple[tuple, np.ndarray] | None = None  # (batch, its residue rows), see _residue_index
        self._claimed: tuple[list[int], list[int]] | None = None  # (sources, bays) of the last batch, all kept
        self._scale_bound = float(np.max(self.scale.real**2 + self.scale.imag**2))  # >= every |scale_q|^2

    # ---- time -------------------------------------------------------------------------------------
    def decay(self, samples: float) -> None:
        """Move time on by `samples` kernel steps (a whole number >= 1, any size)."""
        if self._decay_memo is None or self._decay_memo[0] != samples:
            self._decay_memo = (samples, self.poles ** samples)
        factor = self._decay_memo[1]
        self.cache *= factor  # (empty slots hold zeros)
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
               weights: np.ndarray | None) -> None:
        """Add samples, oldest first: source index, their stencils' bay and first node, amounts (k, 4) (force
        times stencil weights, N), pole weights (k, Q) lambda^(lag - L) (None: all exactly 1)."""
        slot = [b % self.bay_slots for b in bay]
        unique = len(set(sources)) == len(sources)  # one sample per source
        if unique and self._claimed == (sources, bay):  # the last batch's bays: claimed and kept already
            kept = [True] * len(sources)
        else:
            kept = self._claim(sources, slot, bay)
            self._claimed = (sources, bay) if unique else None
        scaled = self.scale if weights is None else weights * self.scale
        loads = amounts[:, :, None] * scaled[..., None, :]  # (k, 4 nodes, Q)
        if unique:
            for k, (source, s, p) in enumerate(zip(sources, slot, first)):
                if kept[k]:
                    self.state[source, s, p: p + 4] += loads[k]
        else:
            nodes = np.array(first)[:, None] + np.arange(4)
            kept = np.array(kept)
            np.add.at(self.state, (np.array(sources)[kept, None], np.array(slot)[kept, None], nodes[kept]), loads[kept])
        self._update_caches(sources, bay, first, amounts, weights, unique)

    def _claim(self, sources: list[int], slot: list[int], bay: list[int]) -> list[bool]:
        """Claim the bay slots of samples in order (a newer bay takes a slot over, older loads lost): whether each
        sample's bay still holds its slot."""
        for source, s, b in zip(sources, slot, bay):
            if self.tags[source, s] != b:
                self.tags[source, s] = b
                self.state[source, s] = 0.0
        return [self.tags[source, s] == b for source, s, b in zip(sources, slot, bay)]

    def _update_caches(self, sources: list[int], bay: list[int], first: list[int], amounts: np.ndarray,
                       weights: np.ndarray | None, unique: bool) -> None:
        """E += weight * sum_a C(offset, p_a, y) amount_a at every held receiver node in range."""
        blocks = self._residue_rows.take(self._residue_index(sources, bay, first), axis=0)  # (k, 4, R, slots, 2Q)
        sums = np.matmul(amounts[:, None, :], blocks.reshape(len(sources), 4, -1))  # (k, 1, R slots 2Q)
        sums = sums.reshape(len(sources), self.receivers, CACHE_SLOTS, -1).view(complex)  # (k, R, slots, Q)
        if weights is not None:
            sums *= weights[:, None, None, :]
        if unique:
            for k, source in enumerate(sources):
                rows = self._rows_seeing[source]
                self.cache[rows] += sums[k, rows]
        else:  # in order, sample by sample (as the native runtime adds them)
            sample, row = np.nonzero(self.seen[:, sources].T)
            np.add.at(self.cache, row, sums[sample, row])

    def _residue_index(self, sources: list[int], bay: list[int], first: list[int]) -> np.ndarray:
        """Residue rows (k, 4 nodes, R, slots) of C(held key's bay - bay, first + a, held key's node) per sample:
        the zero row where a key is empty or out of range. The last batch's are kept (a steady step's samples
        stay on the same nodes for several steps)."""
        batch = (tuple(sources), tuple(bay), tuple(first))
        if self._rows_memo is None or self._rows_memo[0] != batch:
            keys = self.keys[None]  # (1, R, slots)
            offset = np.floor_divide(keys, self.nodes) - np.array(bay, float)[:, None, None]  # (k, R, slots)
            rows = (offset + self.bays) * self.nodes**2 + np.mod(keys, self.nodes)
            rows = rows[:, None] + (np.array(first, float) * self.nodes)[:, None, None, None] \
                + (np.arange(4) * self.nodes)[:, None, None]
            live = (keys != EMPTY) & (np.abs(offset) <= self.bays)  # (k, R, slots)
            self._rows_memo = (batch, np.where(live[:, None], rows, len(self._residue_rows) - 1).astype(np.int64))
        return self._rows_memo[1]

    # ---- values -----------------------------------------------------------------------------------
    def values(self, stencils: Stencils, shift: int = 0,
               moving: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Far-field w (m) from the sources they see at the receivers of the first cache rows, their stencils
        given: (receivers,).

        shift +1: one sample later with no sample entering (E lambda); -1: one sample earlier, before
        `moving` (positions, forces per source: the sample now at lag L) entered: (E - its share) / lambda.
        """
        n = len(stencils.bay)
        firsts = tuple(bay * self.nodes + first for bay, first in zip(stencils.bay, stencils.first))
        for row, key in enumerate(firsts):
            if self._filled[row] != key:
                self._fill(row, key)
        if self._slots_memo[0] != firsts:  # the cache slots of the receivers' stencils (they move slowly)
            self._slots_memo = (firsts, (np.arange(n)[:, None], np.add.outer(firsts, np.arange(4)) % CACHE_SLOTS))
        rows, slots = self._slots_memo[1]
        nodes = self.cache.view(np.float64)[rows, slots]  # (R, 4 y, 2Q)
        e = np.matmul(stencils.weights[:, None, :], nodes)[:, 0].view(complex)  # E: (R, Q)
        if shift == 1:
            e = e * self.poles
        elif shift == -1:
            share = self._share(np.array(stencils.bay), np.array(stencils.first), *moving)
            e = (e - np.einsum("ra,rs,rsaq->rq", stencils.weights, self.seen[:n], share)) / self.poles
        return np.add.reduce(e.real, axis=-1)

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
        self._rows_memo = None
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
