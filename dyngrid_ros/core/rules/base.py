"""
The interface every cell update rule implements (SPEC §2–§3), and how a rule is written.

A rule owns per-cell state in flat numpy arrays whose last axis is the cell
index, so that the scrolling grid can move every state array the same way
without knowing what it holds. One of them, :attr:`Rule.published`, is the
cell's published value (SPEC §2: -1 unknown, else ``round(50 (b + 1))``
clipped to 0..100), which the rule keeps up to date itself: the grid
publishes it as it is.

Writing a rule (``rules/histogramic.py`` is the shortest example):

1. Its parameters: a frozen :class:`~dyngrid_ros.core.params.ParamSet` with a
   :func:`~dyngrid_ros.core.params.param` per parameter (description and range).
2. Its equations as small functions of one cell, decorated with
   :func:`~dyngrid_ros.core.kernels.njit` (numba's ``njit``): the update for one observation ``o``
   (returning the cell's new state), the belief of a state, and, where the
   rule forgets, the forgetting step. Plain floats and ints in and out, named
   after the paper's symbols, with the equation number in a comment.
3. The loops that apply them, the *kernels*, one per operation, decorated
   with :func:`~dyngrid_ros.core.kernels.kernel` and their exact signature
   (``dyngrid_ros.core.kernels``: compiled ahead of time with the package, or by
   numba at run time):

   - ``update_cells(cells, obs, <state arrays>, published, <parameters>)``:
     for each ``i``, cell ``c = checked_cell(cells, i, published.shape[0])``
     (the cells come from the caller: one out of range raises IndexError)
     takes observation ``observation(obs, i)`` (``obs`` holds one value for
     every cell, or one per cell, as :meth:`Rule.update` checks); write its
     new state and ``published[c] = published_value(belief)``.
   - ``forget_cells(<state arrays>, published, <parameters>)``: for every
     known cell (``published[c] >= 0``), one forgetting step; a cell whose
     state is then back at the initial state (within
     :data:`UNKNOWN_TOLERANCE`) is reset to it and gets ``published[c] = -1``,
     the others their new published value. Where the step leaves the initial
     state as it is (a decay), the loop may step every cell and test
     knownness only for the reset: a loop with fewer branches runs faster.
     A rule whose cell is a pair that only decays, with belief the
     difference of the two (evidence, fuzzy), calls :func:`decay_pair`.
   - where the belief is more than plain arithmetic on the state, a
     ``beliefs(<state arrays>, <parameters>, out)`` loop for :meth:`Rule.belief`.

   The parameters go in as arguments: one compiled loop serves every value.
   The Rule passes exactly the signature's types (its own C-contiguous
   state arrays, ints and floats).
4. The :class:`Rule` subclass: ``name``, ``Params``, :meth:`Rule._allocate`
   making the state with :meth:`Rule._state`, :meth:`Rule._update` and
   :meth:`Rule._forget` calling the loops, :attr:`Rule.forgets`, and
   :meth:`Rule.belief` over every cell (through the same per-cell belief, so
   that the published values are that belief's, bit for bit).

``test/core/test_rules.py`` holds every rule's kernels, numba's and those compiled
ahead of time, to the same functions run as plain Python (``.py_func``), and
to the properties of SPEC §2–§3; a new rule is added to its tables
(``DEFAULTS``, ``VARIANTS``). :func:`dyngrid_ros.core.rules.warm_up` runs a rule's
kernels once before the first reading.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any, ClassVar, Mapping

from dyngrid_ros.core.kernels import kernel, njit
from dyngrid_ros.core.params import ParamSet
import numpy as np

__all__ = ['Observations', 'Rule', 'UNKNOWN', 'UNKNOWN_TOLERANCE',
           'checked_cell', 'decay_pair', 'observation', 'published_value']

#: A cell whose state is this close to the initial state after forgetting is
#: unknown again (SPEC §3).
UNKNOWN_TOLERANCE = 1e-3

#: The published value of an unknown cell (SPEC §2).
UNKNOWN = -1

#: One reading's evidence: a float for every cell alike, or one per cell.
Observations = 'float | np.ndarray'


@njit
def published_value(belief: float) -> int:
    """SPEC §2 for a known cell: ``round(50 (b + 1))`` clipped to 0..100."""
    value = np.rint(50.0 * (belief + 1.0))
    return int(min(max(value, 0.0), 100.0))


@kernel('void(float64[::1], float64[::1], int8[::1], float64)')
def decay_pair(empty, occupied, published, decay):
    """
    One forgetting step of a rule whose cell holds a pair with belief ``occupied - empty``.

    Both decay (``*= decay``); a known cell is unknown again once both are
    below :data:`UNKNOWN_TOLERANCE` (evidence's masses, fuzzy's memberships).
    """
    for c in range(empty.shape[0]):
        known = published[c] != UNKNOWN
        empty[c] *= decay                       # an unknown cell's (0, 0) stays (0, 0)
        occupied[c] *= decay
        if known and empty[c] < UNKNOWN_TOLERANCE and occupied[c] < UNKNOWN_TOLERANCE:
            empty[c], occupied[c], known = 0.0, 0.0, False
        published[c] = published_value(occupied[c] - empty[c]) if known else UNKNOWN


@njit
def checked_cell(cells: np.ndarray, i: int, n_cells: int) -> int:
    """
    Give ``cells[i]``, a cell index from the caller; IndexError unless 0 <= it < ``n_cells``.

    One test per cell where numba's ``boundscheck`` tests every array access
    (and, knowing the index is not negative, the compiler drops the
    wrap-around of negative indices): about a quarter of an update's time.
    """
    c = cells[i]
    if not 0 <= c < n_cells:
        raise IndexError('cell index out of range')
    return c


@njit
def observation(obs: np.ndarray, i: int) -> float:
    """Give the observation of a reading's ``i``-th cell: ``obs`` has one, or one per cell."""
    return obs[0] if obs.shape[0] == 1 else obs[i]


class Rule(ABC):
    """
    An occupancy update rule over ``n_cells`` cells (see the module docstring).

    :ivar params: The validated parameters.
    :ivar n_cells: Number of cells.
    :ivar published: int8 per cell, its published value (SPEC §2): -1 while the
        cell is unknown.

    """

    name: ClassVar[str]
    Params: ClassVar[type[ParamSet]]
    #: The sensor model whose cells and observations the rule takes
    #: (:func:`dyngrid_ros.core.sonar.sensor_model`): ``'cone'``, ours (SPEC §5),
    #: for the paper's rules; a baseline may come with its own (``'nav2'``).
    sensor: ClassVar[str] = 'cone'

    def __init__(self, n_cells: int,
                 params: ParamSet | Mapping[str, Any] | None = None) -> None:
        if params is None:
            params = self.Params()
        elif not isinstance(params, ParamSet):
            params = self.Params.from_mapping(params)
        if not isinstance(params, self.Params):
            raise TypeError(
                f'{self.name} needs {self.Params.__name__}, got {type(params).__name__}')
        self.params = params
        self.n_cells = int(n_cells)
        self._arrays: dict[str, tuple[np.ndarray, Any]] = {}
        self.published = self._state('published', (), np.int8, UNKNOWN)
        # The observations of a reading that has one for every cell.
        self._uniform = np.zeros(1)
        self._allocate()

    # -- state ------------------------------------------------------------

    def _state(self, name: str, lead: tuple[int, ...], dtype: Any, initial: Any) -> np.ndarray:
        """Create a state array of shape ``lead + (n_cells,)`` filled with ``initial``."""
        array = np.full(lead + (self.n_cells,), initial, dtype=dtype)
        self._arrays[name] = (array, initial)
        return array

    def state_arrays(self) -> list[tuple[np.ndarray, Any]]:
        """Every per-cell array with its initial value; the cell is the last axis."""
        return list(self._arrays.values())

    def reset(self, cells: np.ndarray | slice | None = None) -> None:
        """Return ``cells`` (all when None) to the initial, unknown state."""
        where = slice(None) if cells is None else cells
        for array, initial in self._arrays.values():
            array[..., where] = initial

    @property
    def known(self) -> np.ndarray:
        """Bool per cell (a new array): touched by a reading and not forgotten since."""
        return self.published >= 0

    @abstractmethod
    def _allocate(self) -> None:
        """Create the rule's state arrays with :meth:`_state`."""

    # -- update -----------------------------------------------------------

    def update(self, cells: np.ndarray, obs: float | np.ndarray) -> None:
        """
        Apply one reading's observations, in the order of ``cells``.

        :param cells: Distinct cell indices (integer array).
        :param obs: Observation in [-1, 1] without 0, either one value for all
            ``cells`` or one per cell; > 0 is surface evidence, < 0 emptiness
            evidence. (That is the cone model's; a rule with a sensor model of
            its own, :attr:`sensor`, says what its observations are.)

        """
        if not len(cells):
            return
        # The kernels take C-contiguous intp cells and float64 observations only.
        if cells.__class__ is not np.ndarray or cells.dtype != np.intp or (
                not cells.flags.c_contiguous):
            cells = np.asarray(cells)
            if cells.dtype.kind not in 'iu' or cells.ndim != 1:
                raise TypeError(f'cells must be a 1-d array of integers, got {cells.dtype} '
                                f'of shape {cells.shape}')
            cells = np.ascontiguousarray(cells, dtype=np.intp)
        if isinstance(obs, np.ndarray) and obs.ndim:
            obs = np.ascontiguousarray(obs, dtype=np.float64)
            if obs.shape != (len(cells),):
                raise ValueError(f'{len(cells)} cells but observations of shape {obs.shape}')
        else:
            self._uniform[0] = float(obs)
            obs = self._uniform
        self._update(cells, obs)

    def update_reading(self, empty: np.ndarray, empty_obs: float | np.ndarray,
                       arc: np.ndarray, arc_obs: float | np.ndarray) -> None:
        """
        Apply one sonar reading: emptiness evidence in its cone, surface on its arc.

        The same as ``update(empty, empty_obs)`` then ``update(arc, arc_obs)``
        (the two sets of cells are disjoint).
        """
        self.update(empty, empty_obs)
        self.update(arc, arc_obs)

    @abstractmethod
    def _update(self, cells: np.ndarray, obs: np.ndarray) -> None:
        """Apply ``obs`` (float64, one value or one per cell) to ``cells`` by the rule's loop."""

    # -- forgetting -------------------------------------------------------

    @property
    def forgets(self) -> bool:
        """Whether the forgetting step changes anything with these parameters."""
        return False

    def forget(self) -> None:
        """
        Run one forgetting step over all cells (SPEC §3).

        Cells whose state is then back at the initial state are unknown again.
        """
        if self.forgets:
            self._forget()

    def _forget(self) -> None:
        """Apply the forgetting step to every known cell by the rule's loop."""

    # -- belief -----------------------------------------------------------

    @abstractmethod
    def belief(self) -> np.ndarray:
        """Belief per cell in [-1, 1] (float64, a new array): +1 occupied, -1 empty."""
