"""Independent parts of a state-space system: the diagonal blocks of a state matrix that a
permutation of the states makes block diagonal.

When the states fall into groups with no entry of ``A`` between any two of them — the weakly
connected components of the graph of ``A``'s non-zeros — a permutation ``P`` of the states
makes ``A`` block diagonal, ``Pᵀ A P = diag(A₁, …, A_k)``.  The inverse of a block-diagonal
matrix is the block-diagonal matrix of the inverses, so with ``B_i`` the rows of ``B`` and
``C_i`` the columns of ``C`` of part i::

    H(s) = C (sI − A)⁻¹ B = Σ_i C_i (sI − A_i)⁻¹ B_i

exactly, and the eigenvalues of ``A`` are the union of those of the ``A_i`` (the
characteristic polynomial of a block-diagonal matrix is the product of its blocks'; Horn &
Johnson, Matrix Analysis, 2nd ed., Cambridge 2013, §0.9.2, block diagonal matrices and direct
sums).  A part no input reaches (``B_i = 0``) or no output sees (``C_i = 0``) adds exactly
nothing to ``H``.

Mechanical models often split so: a vehicle symmetric about its longitudinal
vertical plane, at rest or on a straight track, has its vertical–longitudinal–pitch motions
uncoupled from its lateral–yaw–roll ones (the two 510-state halves of the 1 020-state
benchmark train of five flexible coaches), and vertical forces then reach only one half.  An
eigendecomposition costs O(n³), so solving the parts costs ``Σ n_i³`` instead of ``n³`` — a
quarter for two equal halves, an eighth when one of them carries no response.

The parts are found on the pattern of ``A`` alone (O(non-zeros), scipy's
``connected_components``): an entry that is zero in floating point is zero in every route, so
the split changes no result beyond rounding.  Components that carry a response and have fewer
than ``MIN_PART_STATES`` states are merged into groups of at least that size (a group of
components is still a block-diagonal block), so that many small uncoupled pieces do not each
pay the fixed cost of a route.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .sparsity import sparse_copy
from .statespace import StateSpace

__all__ = ["Parts", "components", "independent_parts", "part_system", "MIN_PART_STATES"]

#: Smallest part solved on its own: smaller components that carry a response are merged into
#: groups of at least this many states (a frequency response's route costs ~10 ms per part
#: besides its decompositions, measured on the coach on its stand, against ~0.1 ms for the
#: eigendecomposition of 32 states)
MIN_PART_STATES = 32


@dataclass(frozen=True, eq=False)
class Parts:
    """The independent parts of a system's states (see the module).

    ``active`` holds, largest first, the sorted state indices of each part that carries a
    response (reached by an input and seen by an output); ``components`` is the number of
    weakly connected components of ``A``'s pattern and ``idle_states`` the number of states in
    components that carry none.
    """

    n_states: int
    components: int
    active: tuple[np.ndarray, ...]
    idle_states: int

    @property
    def cubic_saving(self) -> int:
        """``n³ − Σ nᵢ³`` over the parts solved: what solving by parts saves of an O(n³)
        decomposition, in units of its constant."""
        return self.n_states ** 3 - sum(len(p) ** 3 for p in self.active)

    @property
    def split(self) -> bool:
        """Whether solving by parts differs from solving the whole system: more than one part
        carries a response, or some states carry none."""
        return len(self.active) != 1 or self.idle_states > 0

    def describe(self) -> str:
        """One line: the parts' sizes and the states that carry no response."""
        if not self.active:
            return (f"{self.components} independent parts of A ({self.n_states} states), none "
                    "both reached by an input and seen by an output: H = D + s D1")
        sizes = " + ".join(str(len(p)) for p in self.active)
        text = (f"{self.components} independent parts of A ({self.n_states} states); solved "
                f"by parts of {sizes} states")
        if self.idle_states:
            text += (f"; {self.idle_states} states neither reached by an input nor seen by an "
                     "output add exactly 0")
        return text


def independent_parts(A, B: np.ndarray, C: np.ndarray, sparse_a=None) -> Parts:
    """The :class:`Parts` of the system ``(A, B, C)``.

    ``sparse_a``: a CSR copy of ``A`` when the caller has one
    (:func:`railrig.equations.sparsity.sparse_copy`); otherwise the pattern is read from
    ``A``.

    Examples
    --------
    >>> import numpy as np
    >>> from railrig.equations.decoupling import independent_parts
    >>> A = np.diag([-1.0, -2.0, -3.0]); A[0, 2] = 1.0     # states 0 and 2 coupled, 1 alone
    >>> parts = independent_parts(A, np.array([[1.0], [1.0], [0.0]]), np.eye(3)[:1])
    >>> parts.components, [p.tolist() for p in parts.active], parts.idle_states
    (2, [[0, 2]], 1)
    """
    n = B.shape[0]
    count, label = _components(A, sparse_a)
    reached = np.zeros(count, dtype=bool)
    seen = np.zeros(count, dtype=bool)
    reached[np.unique(label[np.any(B != 0, axis=1)])] = True
    seen[np.unique(label[np.any(C != 0, axis=0)])] = True
    carries = np.flatnonzero(reached & seen)
    members = [np.flatnonzero(label == c) for c in carries]
    idle = n - sum(len(m) for m in members)
    return Parts(n, count, _merged(members), int(idle))


def components(A, sparse_a=None) -> Parts:
    """All independent parts of ``A`` (whatever the inputs and outputs: the eigenvalues of
    every part are eigenvalues of ``A``), as :class:`Parts` with none idle; small components
    merged as in :func:`independent_parts`."""
    count, label = _components(A, sparse_a)
    members = [np.flatnonzero(label == c) for c in range(count)]
    return Parts(int(label.shape[0]), count, _merged(members), 0)


def _components(A, sparse_a) -> tuple[int, np.ndarray]:
    """The number of weakly connected components of the pattern of ``A`` and each state's."""
    S = sparse_a if sparse_a is not None else sparse_copy(A, density=1.0)
    count, label = connected_components(sp.csr_matrix(S), directed=True, connection="weak")
    return int(count), label


def _merged(members: list[np.ndarray]) -> tuple[np.ndarray, ...]:
    """The components ``members`` with those below ``MIN_PART_STATES`` merged into groups of
    at least that size (in the order of their first state), largest first."""
    large = [m for m in members if len(m) >= MIN_PART_STATES]
    small = sorted((m for m in members if len(m) < MIN_PART_STATES), key=lambda m: m[0])
    merged: list[list[np.ndarray]] = []
    group: list[np.ndarray] = []
    for m in small:
        group.append(m)
        if sum(len(g) for g in group) >= MIN_PART_STATES:
            merged.append(group)
            group = []
    if group:
        # the rest joins the last group (or stands alone when it is all there is)
        if merged:
            merged[-1] += group
        else:
            merged.append(group)
    large += [np.sort(np.concatenate(g)) for g in merged]
    large.sort(key=lambda m: (-len(m), m[0]))
    return tuple(large)


def part_system(system: StateSpace, states: np.ndarray, feedthrough: bool = False
                ) -> StateSpace:
    """The part of ``system`` on the given (sorted) state indices: ``A_i``, ``B_i``, ``C_i``,
    its states' labels, all inputs and outputs with their units, no mechanics.  ``D`` and
    ``D1`` are zero (a sum over the parts adds the whole system's feed-throughs once) unless
    ``feedthrough`` (the part stands for the whole system's outputs alone)."""
    idx = np.asarray(states, dtype=int)
    p, m = system.C.shape[0], system.B.shape[1]
    D, D1 = (system.D, system.D1) if feedthrough else (np.zeros((p, m)), None)
    return StateSpace(np.asarray(system.A)[np.ix_(idx, idx)], system.B[idx], system.C[:, idx],
                      D, tuple(system.states[i] for i in idx), system.inputs,
                      system.outputs, D1, system.input_units, system.output_units, None,
                      system.name, dict(system.meta))
