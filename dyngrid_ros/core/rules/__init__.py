"""
The cell update rules, registered by name.

Every module of this package that defines a :class:`Rule` subclass with a
``name`` is found here: adding a rule means adding one module. The paper's six
come first, then ``markov`` (a per-cell Markov chain); a baseline
with its own sensor model (``nav2``, nav2 RangeSensorLayer's model, ported)
comes after them.
"""

from __future__ import annotations

import importlib
import pkgutil
import time
from typing import Any, Mapping

from dyngrid_ros.core.params import ParamError, ParamSet
from dyngrid_ros.core.rules.base import Rule
import numpy as np

__all__ = ['CELL_RULES', 'ParamError', 'Rule', 'RULES', 'make_rule', 'rule_class',
           'warm_up']


def _discover() -> dict[str, type[Rule]]:
    found: dict[str, type[Rule]] = {}
    for info in sorted(pkgutil.iter_modules(__path__), key=lambda i: i.name):
        if info.name == 'base':
            continue
        module = importlib.import_module(f'{__name__}.{info.name}')
        for value in vars(module).values():
            if (isinstance(value, type) and issubclass(value, Rule) and value is not Rule
                    and getattr(value, 'name', None)):
                found[value.name] = value
    # The paper's order: the classic four, the two dynamic ones; then the Markov chain
    # (beyond the paper).
    order = ['probabilistic', 'evidence', 'fuzzy', 'histogramic', 'differential', 'majority',
             'markov']
    return {name: found[name] for name in sorted(
        found, key=lambda n: (order.index(n) if n in order else len(order), n))}


#: Rule classes by name, in the paper's order, then the baselines.
RULES: dict[str, type[Rule]] = _discover()
#: The rules that update the cells and observations of our sonar model (all
#: but those with their own sensor model): what a single cell's series can
#: drive (``dyngrid dynamics``).
CELL_RULES: dict[str, type[Rule]] = {
    name: cls for name, cls in RULES.items() if cls.sensor == 'cone'}


def rule_class(name: str) -> type[Rule]:
    """Find a rule by name, or raise :class:`ParamError` listing the known ones."""
    try:
        return RULES[name]
    except KeyError:
        raise ParamError(
            f'rule={name!r} is not allowed: expected one of {", ".join(RULES)}') from None


def make_rule(name: str, n_cells: int,
              params: ParamSet | Mapping[str, Any] | None = None) -> Rule:
    """Build rule ``name`` over ``n_cells`` cells with ``params`` (defaults if None)."""
    return rule_class(name)(n_cells, params)


def warm_up(name: str, params: ParamSet | Mapping[str, Any] | None = None) -> float:
    """
    Run the kernels that rule ``name`` runs once, before the first reading.

    They are compiled ahead of time, or by numba when their module is
    imported (``dyngrid_ros.core.kernels``); this calls each on a tiny rule
    (readings with one observation for every cell and with one per cell, a
    forgetting step, the belief), so that whatever a first call still sets
    up is done before the first real reading.

    :returns: The seconds it took.
    """
    start = time.perf_counter()
    rule = make_rule(name, 4, params)
    cells = np.arange(4)
    rule.update_reading(cells[:2], -1.0, cells[2:], 1.0)
    rule.update_reading(cells[:2], np.array([-1.0, -0.5]), cells[2:], np.array([0.5, 1.0]))
    rule.forget()
    rule.belief()
    return time.perf_counter() - start
