"""Discrete Bayesian networks as the encounter-model files store them.

A network is a list of variables, each with a number of bins, a set of parents
(an acyclic graph) and a table of counts per parent configuration. Bins are
0-based here; the altitude layer is numbered from 1 only at the user's edge
(:mod:`muas.data.encounter_model.tracks`).

Storage convention (the file format's): the counts of variable ``i`` are an
``r_i × q_i`` matrix whose column ``j`` is the column-major linear index of the
parents' bins, first parent (lowest variable index) fastest. The probability of
bin ``k`` given configuration ``j`` is ``N[k, j] / Σ_k N[k, j]``; a column of
zeros is a configuration never seen in the data.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

from muas.types import FloatArray

IntArray = NDArray[np.int64]

MAX_ENUMERATED_CONFIGURATIONS = 2_000_000
"""Largest joint of a conditioned variable and its ancestors enumerated exactly."""


@dataclass(frozen=True, eq=False)
class BayesianNetwork:
    """One discrete Bayesian network (initial or transition) of an encounter model."""

    labels: tuple[str, ...]
    """Variable names as the file writes them (e.g. ``"\\dot h"``)."""
    bins: tuple[int, ...]
    """Number of bins ``r_i`` of each variable."""
    parents: tuple[tuple[int, ...], ...]
    """Parents of each variable, increasing indices."""
    counts: tuple[FloatArray | None, ...]
    """Counts of each variable, shape ``(r_i, q_i)``; None where the file stores no block."""

    @property
    def n_variables(self) -> int:
        return len(self.labels)

    def configurations(self, variable: int) -> int:
        """``q_i``: the number of parent configurations of ``variable``."""
        return int(np.prod([self.bins[p] for p in self.parents[variable]], dtype=np.int64))

    @cached_property
    def topological_order(self) -> tuple[int, ...]:
        """Every variable after its parents (ties broken by index)."""
        return topological_order(self.parents)

    @cached_property
    def _probabilities(self) -> tuple[tuple[FloatArray, NDArray[np.bool_]] | None, ...]:
        out: list[tuple[FloatArray, NDArray[np.bool_]] | None] = []
        for block in self.counts:
            if block is None:
                out.append(None)
                continue
            totals = block.sum(axis=0)
            seen = totals > 0
            probs = np.zeros_like(block)
            probs[:, seen] = block[:, seen] / totals[seen]
            out.append((probs, seen))
        return tuple(out)

    def probabilities(self, variable: int) -> tuple[FloatArray, NDArray[np.bool_]]:
        """``(P, seen)``: ``P[k, j]`` = P(bin k | configuration j), zero columns where not seen."""
        entry = self._probabilities[variable]
        if entry is None:
            raise ValueError(f"variable {self.labels[variable]!r} has no counts in this network")
        return entry

    @cached_property
    def _cumulative_tables(self) -> tuple[FloatArray | None, ...]:
        out: list[FloatArray | None] = []
        for entry in self._probabilities:
            if entry is None:
                out.append(None)
                continue
            probs, seen = entry
            cumulative = np.cumsum(probs, axis=0)
            # Scale each column to end at exactly 1 so that rounding never selects a
            # trailing bin of probability zero (u < 1 always).
            cumulative /= np.where(seen, cumulative[-1], 1.0)
            out.append(cumulative)
        return tuple(out)

    def cumulative_table(self, variable: int) -> tuple[FloatArray, NDArray[np.bool_]]:
        """``(C, seen)``: the cumulative of :meth:`probabilities` down each column, seen
        columns scaled to end at 1 (per variable once: a track draws every second)."""
        _, seen = self.probabilities(variable)
        table = self._cumulative_tables[variable]
        assert table is not None  # probabilities() raised where there are no counts
        return table, seen

    def parent_configuration(self, variable: int, states: IntArray) -> IntArray:
        """Column index of each row's parent bins; ``states`` is (n, n_variables) bins."""
        parents, strides = self._strides[variable]
        if parents.size == 0:
            return np.zeros(states.shape[0], dtype=np.int64)
        index: IntArray = states[:, parents] @ strides
        return index

    def parent_strides(self, variable: int) -> tuple[IntArray, IntArray]:
        """``variable``'s parents and their strides in :meth:`parent_configuration`."""
        return self._strides[variable]

    @cached_property
    def _strides(self) -> tuple[tuple[IntArray, IntArray], ...]:
        """Per variable its parents and their column-major strides (integers: exact)."""
        out = []
        for variable in range(self.n_variables):
            parents = np.asarray(self.parents[variable], dtype=np.int64)
            sizes = [self.bins[p] for p in self.parents[variable]]
            strides = np.cumprod([1, *sizes[:-1]], dtype=np.int64)[: len(sizes)]
            out.append((parents, strides))
        return tuple(out)

    def draw(
        self,
        variable: int,
        states: IntArray,
        rng: np.random.Generator,
        unseen: IntArray | None = None,
    ) -> IntArray:
        """Draw the bin of ``variable`` for every row of ``states`` given its parents.

        Rows whose parent configuration was never seen get ``unseen`` (one bin per
        row) or, without it, a bin drawn uniformly.
        """
        cumulative_table, seen = self.cumulative_table(variable)
        columns = self.parent_configuration(variable, states)
        cumulative = cumulative_table[:, columns]  # (r, n)
        fresh = ~seen[columns]
        u: FloatArray = rng.random((states.shape[0],))
        drawn: IntArray = (u[None, :] >= cumulative).sum(axis=0).astype(np.int64)
        if fresh.any():
            if unseen is not None:
                drawn[fresh] = unseen[fresh]
            else:
                drawn[fresh] = rng.integers(0, self.bins[variable], int(fresh.sum()))
        return drawn

    def ancestors(self, variable: int) -> tuple[int, ...]:
        """Every ancestor of ``variable``, increasing indices."""
        found: set[int] = set()
        stack = list(self.parents[variable])
        while stack:
            node = stack.pop()
            if node not in found:
                found.add(node)
                stack.extend(self.parents[node])
        return tuple(sorted(found))

    def sample(
        self,
        n: int,
        rng: np.random.Generator,
        evidence: tuple[int, int] | None = None,
    ) -> IntArray:
        """``n`` joint samples, shape (n, n_variables), bins 0-based.

        ``evidence = (variable, bin)`` conditions exactly on that variable's bin:
        its ancestors are drawn from their posterior (enumerated), every other
        variable forward given its parents. Raises ValueError when the evidence
        has probability zero.
        """
        states = np.zeros((n, self.n_variables), dtype=np.int64)
        fixed: set[int] = set()
        if evidence is not None:
            variable, value = evidence
            fixed = self._draw_given(variable, value, states, rng)
        for variable in self.topological_order:
            if variable not in fixed:
                states[:, variable] = self.draw(variable, states, rng)
        return states

    def _draw_given(
        self, variable: int, value: int, states: IntArray, rng: np.random.Generator
    ) -> set[int]:
        """Fill ``variable`` = ``value`` and its ancestors from their posterior."""
        ancestors = self.ancestors(variable)
        shape = tuple(self.bins[a] for a in ancestors)
        size = int(np.prod(shape, dtype=np.int64))
        if size > MAX_ENUMERATED_CONFIGURATIONS:
            raise ValueError(
                f"conditioning on {self.labels[variable]!r} would enumerate {size} configurations "
                f"of its ancestors (at most {MAX_ENUMERATED_CONFIGURATIONS})"
            )
        table = np.zeros((size, self.n_variables), dtype=np.int64)
        if ancestors:
            grid = np.indices(shape).reshape(len(ancestors), -1)
            table[:, list(ancestors)] = grid.T
        table[:, variable] = value
        weight = np.ones(size)
        for node in (*ancestors, variable):
            probs, _ = self.probabilities(node)
            weight *= probs[table[:, node], self.parent_configuration(node, table)]
        total = weight.sum()
        if not total > 0:
            raise ValueError(f"{self.labels[variable]!r} bin {value} has probability zero")
        chosen = rng.choice(size, size=states.shape[0], p=weight / total)
        states[:, list((*ancestors, variable))] = table[chosen][:, list((*ancestors, variable))]
        return {*ancestors, variable}


def topological_order(parents: tuple[tuple[int, ...], ...]) -> tuple[int, ...]:
    """Order the variables so that parents come first; ValueError on a cycle."""
    remaining = {i: set(p) for i, p in enumerate(parents)}
    order: list[int] = []
    while remaining:
        ready = sorted(i for i, p in remaining.items() if not p)
        if not ready:
            raise ValueError("the graph has a cycle")
        for i in ready:
            order.append(i)
            del remaining[i]
        for p in remaining.values():
            p.difference_update(ready)
    return tuple(order)
