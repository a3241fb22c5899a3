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
* ``cache`` (receiver, source, slot, q): E_q at the receiver nodes of :data:`CACHE_SLOTS` slots, keyed
  by bay * (J + 1) + y (slot = key mod CACHE_SLOTS, so any 8 consecutive nodes fit); a new key is
  filled from ``state`` (sum over the bays in range), then updated with every sample absorbed.

The runtime's twin is the far-field part of rail_stream.c; both follow this arithmetic in this order.
"""

from __future__ import annotations

import numpy as np

from .kernel import GreenKernel, complex_pairs, from_pairs

CACHE_SLOTS = 8  # receiver nodes whose E is kept per (receiver, source): a stencil now and one sample ahead
HELD_BEHIND, HELD_AHEAD = 2, 5  # keys kept around a stencil's first key k0: k0 - 2 .. k0 + 5 (others dropped)
EMPTY = -(2.0**62)  # tag / key of an unused slot (exact in float64: states serialise as float64)
LARGEST_SCALE = 1e100  # past this |scale| the lazy states are rescaled to scale 1


def bay_slots(kernel: GreenKernel) -> int:
    """Bay slots per source: the power of two >= 2 (2B + 1), B the kernel's bays."""
    return 1 << (2 * kernel.residues.shape[0] - 1).bit_length()


class FarField:
    """Pole states of the samples older than the near lags, for S sources and R receivers (see module doc)."""

    def __init__(self, kernel: GreenKernel, sources: int, receivers: int) -> None:
        self.kernel, self.sources, self.receivers = kernel, int(sources), int(receivers)
        self.poles, self.residues = kernel.poles, kernel.residues
        self.nodes = self.residues.shape[1]
        self.bays = (self.residues.shape[0] - 1) // 2
        self.bay_slots = bay_slots(kernel)
        self.reset()

    def reset(self) -> None:
        """No history: all states zero, all slots empty."""
        q = self.poles.size
        self.tags = np.full((self.sources, self.bay_slots), EMPTY)
        self.state = np.zeros((self.sources, self.bay_slots, self.nodes, q), complex)
        self.scale = np.ones(q, complex)
        self.keys = np.full((self.receivers, self.sources, CACHE_SLOTS), EMPTY)
        self.cache = np.zeros((self.receivers, self.sources, CACHE_SLOTS, q), complex)

    # ---- time -------------------------------------------------------------------------------------
    def decay(self, samples: float) -> None:
        """Move time on by `samples` kernel steps (a whole number >= 1, any size)."""
        factor = self.poles ** samples
        self.cache *= factor  # (empty slots hold zeros)
        scale = self.scale / factor
        if np.all(scale.real**2 + scale.imag**2 <= LARGEST_SCALE**2):  # false for inf and NaN too
            self.scale = scale
        else:
            self.state *= factor / self.scale
            self.scale = np.ones_like(self.scale)

    def absorb(self, sources: np.ndarray, positions: np.ndarray, forces: np.ndarray, weights: np.ndarray) -> None:
        """Add samples (source index, position m, force N, pole weights (k, Q) lambda^(lag - L)), oldest first."""
        bay, first, stencil = self.kernel.source_stencil(np.asarray(positions, float))
        slot = bay % self.bay_slots
        for k in range(bay.size):  # claim the bays in order: a newer bay takes a slot over, older loads lost
            if self.tags[sources[k], slot[k]] != bay[k]:
                self.tags[sources[k], slot[k]] = bay[k]
                self.state[sources[k], slot[k]] = 0.0
        kept = self.tags[sources, slot] == bay
        amounts = np.asarray(forces, float)[:, None] * stencil  # (k, 4), N on the source nodes
        nodes = first[:, None] + np.arange(4)
        loads = amounts[:, :, None] * (weights * self.scale)[:, None, :]
        np.add.at(self.state, (sources[kept, None], slot[kept, None], nodes[kept]), loads[kept])
        self._update_caches(sources, bay, nodes, amounts, weights)

    def _update_caches(self, sources: np.ndarray, bay: np.ndarray, nodes: np.ndarray, amounts: np.ndarray,
                       weights: np.ndarray) -> None:
        """E += weight * sum_a C(offset, p_a, y) amount_a at every held receiver node in range."""
        keys = self.keys[:, sources]  # (R, k, slots)
        receiver_bay, node = np.divmod(keys, self.nodes)
        offset = receiver_bay - bay[None, :, None]
        live = (keys != EMPTY) & (np.abs(offset) <= self.bays)
        if not live.any():
            return
        r, k, s = np.nonzero(live)
        blocks = self.residues[offset[r, k, s].astype(np.int64)[:, None] + self.bays, nodes[k],
                               node[r, k, s].astype(np.int64)[:, None]]  # (hits, 4, Q)
        sums = (blocks * amounts[k][:, :, None]).sum(axis=1)
        np.add.at(self.cache, (r, sources[k], s), sums * weights[k])

    # ---- values -----------------------------------------------------------------------------------
    def values(self, rows: np.ndarray, positions: np.ndarray, shift: int = 0,
               moving: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
        """Far-field w (m) at receivers (cache rows, positions m) from each source: (receivers, S).

        shift +1: one sample later with no sample entering (E lambda); -1: one sample earlier, before
        `moving` (positions, forces per source: the sample now at lag L) entered: (E - its share) / lambda.
        """
        bay, first, stencil = self.kernel.source_stencil(np.asarray(positions, float))
        keys = bay[:, None] * self.nodes + first[:, None] + np.arange(4)  # (R, 4)
        self._fill(rows, keys)
        slots = (keys % CACHE_SLOTS).astype(np.int64)
        nodes = self.cache[rows[:, None, None], np.arange(self.sources)[None, :, None], slots[:, None, :]]
        if shift == 1:
            nodes = nodes * self.poles
        elif shift == -1:
            nodes = (nodes - self._share(bay, first, *moving)) / self.poles
        return np.einsum("ra,rsaq->rs", stencil, nodes).real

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

    def _fill(self, rows: np.ndarray, keys: np.ndarray) -> None:
        """Compute E for the cache keys that are not held yet (from the source states) and drop the held keys
        far from them (a moving receiver leaves its old nodes: no more updates for them)."""
        slots = (keys % CACHE_SLOTS).astype(np.int64)
        for r, row in enumerate(rows):
            held = self.keys[row]  # (S, slots), a view
            far = (held != EMPTY) & ((held < keys[r, 0] - HELD_BEHIND) | (held > keys[r, 0] + HELD_AHEAD))
            if far.any():
                held[far] = EMPTY
                self.cache[row][far] = 0.0
            for source, a in zip(*np.nonzero(held[:, slots[r]] != keys[r])):
                held[source, slots[r, a]] = keys[r, a]
                self.cache[row, source, slots[r, a]] = self._node_value(source, int(keys[r, a]))

    def _node_value(self, source: int, key: int) -> np.ndarray:
        receiver_bay, node = divmod(key, self.nodes)
        offset = receiver_bay - self.tags[source]
        live = (self.tags[source] != EMPTY) & (np.abs(offset) <= self.bays)
        blocks = self.residues[offset[live].astype(np.int64) + self.bays, :, node]  # (bays, p, Q)
        return np.einsum("bpq,bpq->q", blocks, self.state[source, live]) / self.scale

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

    def size(self) -> int:
        """float64 values in :meth:`arrays`."""
        return sum(a.size for a in self.arrays())
