"""
What ``dyngrid calibrate`` optimises, and how a log is scored for it (no ROS import).

A log with no ground truth still has its own test: the map published before
each fresh echo is a prediction of that echo. Three ways of scoring it:

- the **echo test** (:mod:`dyngrid_ros.evaluation.echo`): supported,
  contradicted and phantom shares of the fresh echoes;
- a **forward-model likelihood** (:class:`ForwardScorer`, after Thrun,
  "Learning occupancy grid maps with forward sensor models", Autonomous
  Robots 15, 2003): the probability, under a sonar's forward model of the
  map, of the range each fresh reading gave. A map cell's value is the
  probability that it is occupied (percent; unknown is 0.5). Along the
  transducer's axis and two rays ``ray_angle`` either side, the distance
  bins (one per cell) are occupied with ``q_k = 1 - prod(1 - p)`` over the
  cells the rays meet in bin ``k``; the first return is at bin ``k`` with
  ``q_k prod_{j<k} (1 - q_j)``, blurred by a Gaussian of ``sigma``; with
  ``p_random`` the reading is anything in ``[0, max_range)`` at random. A
  reading without echo has the probability that no bin up to ``max_range``
  returns. The score is the mean log-likelihood per reading (nats; higher is
  better). It is a proper score: a map cannot gain by saying "unknown" where
  it could know, since 0.5 everywhere makes every range improbable.

- the **echo test on the axis** (:data:`AXIS`): an echo whose arc cells
  within 4 deg of the axis the map shows free is *axis-contradicted*.

The objective (:func:`objective`, :data:`OBJECTIVE`: supported - 3
contradicted - 3 phantom - 2 axis-contradicted - 0.5 uncertain, shares of
the fresh echoes) was chosen by measuring the candidates against the
ground truth of simulated scenes (``tools/calibration_study.py``,
``docs/calibration.md``). The search space of a rule (:func:`default_space`)
is the sonar model's parameters and the rule's own, within their declared
ranges; a space file (:func:`load_space`) narrows or widens it.
"""

from __future__ import annotations

from collections import deque
from dataclasses import asdict, dataclass, field
import math
from typing import Any, Iterable, Mapping, Sequence

from dyngrid_ros.core.config import MapperConfig
from dyngrid_ros.core.params import ParamError
from dyngrid_ros.core.rules import rule_class
from dyngrid_ros.core.sonar import SonarParams
from dyngrid_ros.evaluation.echo import (arc_and_path_cells, EchoMetrics, EchoScorer,
                                         EchoTestConfig)
import numpy as np

__all__ = ['AXIS', 'Dimension', 'Figures', 'ForwardConfig', 'ForwardScorer', 'OBJECTIVES',
           'ReplayCache', 'SONAR_SPACE', 'RULE_SPACES', 'SpanScorer', 'USE_LIKELIHOOD',
           'apply_values', 'default_space', 'default_values', 'evaluate', 'evaluate_all',
           'load_space', 'objective', 'parse_span', 'sample_values', 'spearman', 'truth_score']


# -- the forward model --------------------------------------------------------------


@dataclass(frozen=True)
class ForwardConfig:
    """The forward sensor model of :class:`ForwardScorer` (see the module docstring)."""

    sigma: float = 0.1
    p_random: float = 0.05
    ray_angle: float = math.radians(5.0)
    rays: int = 3
    #: The rays as a mixture: the echo came back along one of them (weighted by the beam
    #: pattern, a Gaussian of ``beam_sigma`` off the axis), not from the nearest cell of all.
    mixture: bool = False
    beam_sigma: float = math.radians(7.5)
    start: float = 0.1
    unknown: float = 0.5
    clip: float = 0.001


#: The forward model over the whole cone of a Pioneer transducer.
CONE = ForwardConfig(ray_angle=math.radians(15.0), rays=7)
#: The rays of the whole cone as a mixture (see :attr:`ForwardConfig.mixture`).
RAYS = ForwardConfig(ray_angle=math.radians(15.0), rays=7, mixture=True)


@dataclass
class ForwardMetrics:
    """The forward-model likelihood of one run: mean log-likelihood per reading (nats)."""

    readings: int = 0
    echoes: int = 0
    no_echoes: int = 0
    log_likelihood: float | None = None
    echo_log_likelihood: float | None = None

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


class ForwardScorer:
    """
    Accumulate the forward-model likelihood over a replay, frame by frame.

    ``cache``: a dict that replays of one log share: the cells and the range
    kernel of each reading's rays, which depend on where the robot was and on
    the map's window, not on the map's values.
    """

    KEEP = 8

    def __init__(self, config: ForwardConfig | None = None, *,
                 span_ns: tuple[int, int] | None = None,
                 cache: dict[tuple, Any] | None = None) -> None:
        self.config = config or ForwardConfig()
        self.span_ns = span_ns
        self._cache = cache
        self._maps: deque[tuple[int, Any, np.ndarray]] = deque(maxlen=self.KEEP)
        self._previous: dict[int, float] = {}
        self._sum = 0.0
        self._echo_sum = 0.0
        self._echoes = 0
        self._no_echoes = 0

    def add(self, frame: Any) -> None:
        """Take the next frame of a replay: a map or a reading (others are ignored)."""
        if hasattr(frame, 'header_ns'):
            # The data may be a view of the mapper's buffer: keep a copy.
            self._maps.append((frame.header_ns, frame.grid,
                               np.array(frame.grid.data, np.int8).reshape(-1)))
        elif hasattr(frame, 'range_'):
            self.add_reading(frame.stamp_ns, frame.sensor, frame.range_, frame.min_range,
                             frame.max_range, frame.sensor_pose)

    def add_reading(self, stamp_ns: int, sensor: int, range_: float, min_range: float,
                    max_range: float, sensor_pose: tuple[float, float, float] | None) -> None:
        """Score one fresh reading against the newest map older than it."""
        previous = self._previous.get(sensor)
        self._previous[sensor] = range_
        if previous == range_ or sensor_pose is None or math.isnan(range_):
            return
        if self.span_ns is not None and not self.span_ns[0] <= stamp_ns < self.span_ns[1]:
            return
        echo = math.isfinite(range_) and min_range <= range_ < max_range * (1.0 - 1e-6)
        if not echo and not (range_ == math.inf or range_ >= max_range):
            return              # too near (-inf): no statement about the cone
        chosen = None
        for header_ns, grid, data in reversed(self._maps):
            if header_ns < stamp_ns:
                chosen = grid, data
                break
        if chosen is None:
            return
        value = self._log_likelihood(*chosen, tuple(sensor_pose), range_ if echo else None,
                                     max_range)
        self._sum += value
        if echo:
            self._echoes += 1
            self._echo_sum += value
        else:
            self._no_echoes += 1

    def _geometry(self, grid: Any, pose: tuple[float, float, float], range_: float | None,
                  max_range: float) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """
        Give the rays' cells of one reading: flat indices, which count, and the kernel.

        Without ``mixture`` the cells of a bin are sorted and a cell met by two
        rays in one bin counts once; the kernel is the Gaussian of the range
        over the bins (None without echo).
        """
        cfg = self.config
        res = float(grid.resolution)
        reach = max_range if range_ is None else min(max_range, range_ + 3.0 * cfg.sigma)
        d = np.arange(cfg.start + 0.5 * res, reach, res)
        x, y, yaw = pose
        n = cfg.rays
        angles = yaw + (np.linspace(-cfg.ray_angle, cfg.ray_angle, n) if n > 1 else np.zeros(1))
        cols = np.floor((x + d[:, None] * np.cos(angles) - grid.origin_x) / res).astype(np.intp)
        rows = np.floor((y + d[:, None] * np.sin(angles) - grid.origin_y) / res).astype(np.intp)
        inside = (cols >= 0) & (cols < grid.width) & (rows >= 0) & (rows < grid.height)
        kernel = None if range_ is None else (
            np.exp(-0.5 * ((range_ - d) / cfg.sigma) ** 2)
            / (cfg.sigma * math.sqrt(2.0 * math.pi)))
        if cfg.mixture:
            return np.where(inside, rows * grid.width + cols, 0), inside, kernel
        cell = np.sort(np.where(inside, rows * grid.width + cols, -1), axis=1)
        counted = cell >= 0
        counted[:, 1:] &= cell[:, 1:] != cell[:, :-1]
        return np.maximum(cell, 0), counted, kernel

    def _log_likelihood(self, grid: Any, data: np.ndarray, pose: tuple[float, float, float],
                        range_: float | None, max_range: float) -> float:
        cfg = self.config
        cache = self._cache
        if cache is None:
            index, counted, kernel = self._geometry(grid, pose, range_, max_range)
        else:
            key = (cfg, grid.origin_x, grid.origin_y, grid.resolution, grid.width,
                   grid.height, pose, range_, max_range)
            found = cache.get(key)
            if found is None:
                found = cache[key] = self._geometry(grid, pose, range_, max_range)
            index, counted, kernel = found
        # The map's values as probabilities (unknown is cfg.unknown), kept off 0 and 1.
        values = data[index]
        p = np.clip(np.where(values < 0, cfg.unknown, values / 100.0), cfg.clip,
                    1.0 - cfg.clip)
        p = np.where(counted, p, 0.0)
        if cfg.mixture:
            n = p.shape[1]
            offsets = np.linspace(-cfg.ray_angle, cfg.ray_angle, n) if n > 1 else np.zeros(1)
            weight = np.exp(-0.5 * (offsets / cfg.beam_sigma) ** 2)
            weight /= weight.sum()
            through = np.cumprod(1.0 - p, axis=0)
            if range_ is None:
                return math.log((1.0 - cfg.p_random) * float(weight @ through[-1])
                                + cfg.p_random)
            before = np.vstack([np.ones((1, n)), through[:-1]])
            density = float(weight @ ((p * before).T @ kernel))
            return math.log((1.0 - cfg.p_random) * density + cfg.p_random / max_range)
        q = 1.0 - np.prod(1.0 - p, axis=1)
        through = np.concatenate([[1.0], np.cumprod(1.0 - q)])
        first = q * through[:-1]
        if range_ is None:
            return math.log((1.0 - cfg.p_random) * through[-1] + cfg.p_random)
        density = float(first @ kernel)
        return math.log((1.0 - cfg.p_random) * density + cfg.p_random / max_range)

    def result(self) -> ForwardMetrics:
        n = self._echoes + self._no_echoes
        return ForwardMetrics(
            readings=n, echoes=self._echoes, no_echoes=self._no_echoes,
            log_likelihood=self._sum / n if n else None,
            echo_log_likelihood=self._echo_sum / self._echoes if self._echoes else None)


# -- the figures of a span ------------------------------------------------------------


@dataclass
class Figures:
    """
    The echo test and the likelihood of one span, as ``dyngrid calibrate`` reports them.

    ``supported``, ``contradicted``, ``uncertain`` and ``phantom`` are percent
    of the fresh echoes scored (``echoes``); ``log_likelihood`` the forward
    model's mean per reading; ``objective`` the value searched (higher is
    better).
    """

    supported: float | None = None
    contradicted: float | None = None
    phantom: float | None = None
    uncertain: float | None = None
    axis_contradicted: float | None = None
    echoes: int = 0
    log_likelihood: float | None = None
    objective: float | None = None
    truth: dict[str, Any] | None = None

    def as_dict(self) -> dict[str, Any]:
        out = asdict(self)
        if out['truth'] is None:
            del out['truth']
        return out


#: The echo test on the acoustic axis: an echo is *axis-contradicted* when the
#: map shows every arc cell within 4 deg of the axis free (the sound came back
#: from there in most cases). A map that clears what the sonar sees obliquely
#: (the ground truth's face false-free) is caught by it long before the whole
#: arc is shown free.
AXIS = EchoTestConfig(arc_angle=math.radians(4.0))


#: The candidate objectives (higher is better), by name: what the study compares.
#: Each takes the echo test, the echo test on the axis and the likelihood.
OBJECTIVES = {
    'echo': lambda e, a, f: _echo_score(e, 1.0),
    'echo_strict': lambda e, a, f: _echo_score(e, 3.0),
    'likelihood': lambda e, a, f: f.log_likelihood,
    'echo_likelihood': lambda e, a, f: f.echo_log_likelihood,
    'combined': lambda e, a, f: _combined(e, f),
    'combined_phantom': lambda e, a, f: _combined(e, f, phantom=3.0),
    'axis': lambda e, a, f: _axis_score(e, a, phantom=3.0, axis=1.0, uncertain=0.0),
    'axis_uncertain': lambda e, a, f: _axis_score(e, a, phantom=5.0, axis=1.0, uncertain=0.5),
    'axis_strict': lambda e, a, f: _axis_score(e, a, phantom=3.0, axis=2.0, uncertain=0.5),
    'axis_phantom': lambda e, a, f: _axis_score(e, a, phantom=6.0, axis=2.0, uncertain=0.5),
}
#: The objectives that take the likelihood (the others do not need it computed).
USE_LIKELIHOOD = frozenset({'likelihood', 'echo_likelihood', 'combined', 'combined_phantom'})
#: The objective ``dyngrid calibrate`` maximises (chosen by the study, see docs).
OBJECTIVE = 'axis_strict'
#: The weight of the likelihood in the combined objective.
LIKELIHOOD_WEIGHT = 0.1


def _combined(echo: EchoMetrics, forward: ForwardMetrics, phantom: float = 1.0
              ) -> float | None:
    """
    Give the echo test's supported - 3 contradicted - phantom, plus 0.1 x the log-likelihood.

    The echo test's terms rank maps as the ground truth does where the robot
    moves, and weigh the contradicted echo (the map showing free where the
    sonar heard something) three times; the likelihood alone is fooled by a
    map that clears everything but one spot per echo. The likelihood's term
    makes unknown cells on the path cost (a map does not win by hiding) and
    orders maps the echo test calls equal.
    """
    score = _echo_score(echo, 3.0, phantom)
    if score is None or forward.log_likelihood is None:
        return None
    return score + LIKELIHOOD_WEIGHT * forward.log_likelihood


def _axis_score(echo: EchoMetrics, on_axis: EchoMetrics, *, phantom: float, axis: float,
                uncertain: float) -> float | None:
    """
    Give supported - 3 contradicted - the weighed phantom, axis-contradicted and uncertain.

    Shares of the fresh echoes (phantom: of those with a path).
    """
    if echo.supported_share is None or on_axis.contradicted_share is None:
        return None
    return (echo.supported_share - 3.0 * echo.contradicted_share
            - phantom * (echo.phantom_share or 0.0) - axis * on_axis.contradicted_share
            - uncertain * echo.uncertain_share)


def _echo_score(echo: EchoMetrics, weight: float, phantom: float = 1.0) -> float | None:
    """Supported - ``weight`` x contradicted - ``phantom`` x phantom (shares; uncertain 0)."""
    if echo.supported_share is None:
        return None
    return (echo.supported_share - weight * echo.contradicted_share
            - phantom * (echo.phantom_share or 0.0))


def objective(echo: EchoMetrics, axis: EchoMetrics, forward: ForwardMetrics,
              name: str = OBJECTIVE) -> float | None:
    """Give the value of objective ``name`` (higher is better; None if nothing was scored)."""
    return OBJECTIVES[name](echo, axis, forward)


class ReplayCache:
    """
    What the scorers of one log compute alike for every configuration, kept between replays.

    The cells an echo's arc and path cover, the cells of a reading's rays and
    the visible faces of a published map depend on where the robot was and on
    the map's window, both given by the odometry alone, not on the map's
    values: the replays of one log through many parameter sets (the trials of
    a search) look them up instead of computing them again. Keyed by
    everything they are computed from, so a map another configuration
    publishes elsewhere is computed, not mistaken. One cache per log.
    """

    def __init__(self) -> None:
        self._echo: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}
        self.forward: dict[tuple, Any] = {}
        self.faces: dict[tuple, np.ndarray] = {}

    def echo_cells(self, *args: Any) -> tuple[np.ndarray, np.ndarray]:
        """:func:`~dyngrid_ros.evaluation.echo.arc_and_path_cells`, remembered."""
        found = self._echo.get(args)
        if found is None:
            found = self._echo[args] = arc_and_path_cells(*args)
        return found

    def __len__(self) -> int:
        return len(self._echo) + len(self.forward) + len(self.faces)


class SpanScorer:
    """
    Score the frames of a replay whose readings fall in ``span_ns`` (a time span).

    Maps are taken from the whole replay (the map before the span's first echo
    is the one the robot drove by); only the readings in the span are scored.
    With ``truth``, a :class:`~dyngrid_ros.evaluation.scene.SceneScorer`
    scores the maps published in the span against the ground truth.
    """

    def __init__(self, span_ns: tuple[int, int] | None = None, *, truth: bool = False,
                 forward: ForwardConfig | None = None, cone: bool = False,
                 cache: ReplayCache | None = None, likelihood: bool = True) -> None:
        self.span_ns = span_ns
        cells = {} if cache is None else {'cells': cache.echo_cells}
        self.echo = EchoScorer(**cells)
        self.axis = EchoScorer(AXIS, **cells)
        memo = None if cache is None else cache.forward
        # Without ``likelihood`` the forward model is not computed (log_likelihood None).
        self.forward = (ForwardScorer(forward, span_ns=span_ns, cache=memo) if likelihood
                        else None)
        self.cone = ForwardScorer(CONE, span_ns=span_ns, cache=memo) if cone else None
        self.rays = ForwardScorer(RAYS, span_ns=span_ns, cache=memo) if cone else None
        self.scene = None
        if truth:
            from dyngrid_ros.evaluation.scene import SceneScorer
            self.scene = SceneScorer(faces=None if cache is None else cache.faces)

    def add(self, frame: Any) -> None:
        span = self.span_ns
        if self.cone is not None:
            self.cone.add(frame)
            self.rays.add(frame)
        forward = self.forward
        if hasattr(frame, 'range_'):
            if forward is not None:
                forward.add(frame)
            if span is None or span[0] <= frame.stamp_ns < span[1]:
                self.echo.add(frame)
                self.axis.add(frame)
            return
        self.echo.add(frame)
        self.axis.add(frame)
        if forward is not None:
            forward.add(frame)
        if self.scene is not None:
            if hasattr(frame, 'header_ns') and span is not None and (
                    frame.stamp_ns < span[0]):
                return
            self.scene.add(frame)

    def result(self, name: str = OBJECTIVE) -> Figures:
        echo, axis = self.echo.result(), self.axis.result()
        forward = self.forward.result() if self.forward is not None else ForwardMetrics()

        def pct(share: float | None) -> float | None:
            return None if share is None else 100.0 * share
        truth = None
        if self.scene is not None:
            s = self.scene.result()
            truth = {'face_recall': s.face_recall, 'face_false_free': s.face_false_free,
                     'face_coverage': s.face_coverage,
                     'occupied_precision': s.occupied_precision,
                     'occupied_recall': s.occupied_recall, 'false_free_rate': s.false_free_rate,
                     'tso_median': s.tso.median, 'tsh_median': s.tsh.median,
                     'tso_never': s.tso.never, 'tsh_never': s.tsh.never,
                     'tso_events': s.tso.events, 'tsh_events': s.tsh.events}
        return Figures(supported=pct(echo.supported_share),
                       contradicted=pct(echo.contradicted_share),
                       phantom=pct(echo.phantom_share), uncertain=pct(echo.uncertain_share),
                       axis_contradicted=pct(axis.contradicted_share),
                       echoes=echo.scored, log_likelihood=forward.log_likelihood,
                       objective=objective(echo, axis, forward, name), truth=truth)


def parse_span(text: str, option: str = '--fit') -> tuple[float, float]:
    """Parse ``A:B``, fractions of a bag's duration with 0 <= A < B <= 1."""
    a, sep, b = text.partition(':')
    try:
        low, high = float(a), float(b)
    except ValueError:
        low = high = math.nan
    if not sep or not (0.0 <= low < high <= 1.0):
        raise ParamError(f'{option} {text!r} is not A:B with 0 <= A < B <= 1 (fractions of '
                         "each bag's duration, e.g. 0:0.5)")
    return low, high


# -- the search space ----------------------------------------------------------------


@dataclass(frozen=True)
class Dimension:
    """
    One searched parameter: a node parameter name and its range or choices.

    ``low``/``high`` for numbers (``log`` for a log scale), ``choices`` for
    strings and booleans.
    """

    name: str
    kind: type
    low: float | None = None
    high: float | None = None
    choices: tuple[Any, ...] = ()
    log: bool = False

    def describe(self) -> str:
        if self.choices:
            return f'{self.name} in {{{", ".join(str(c) for c in self.choices)}}}'
        what = 'int' if self.kind is int else 'float'
        scale = ', log' if self.log else ''
        return f'{self.name} in [{self.low:g}, {self.high:g}] ({what}{scale})'

    def as_dict(self) -> dict[str, Any]:
        if self.choices:
            return {'choices': list(self.choices)}
        return {'low': self.low, 'high': self.high, 'log': self.log}


#: The sonar model's searched ranges (inside the declared ones of SonarParams).
SONAR_SPACE: dict[str, Any] = {
    'arc_width': (0.0, 0.4),
    'arc_behind': (0.0, 1.0),
    'arc_fraction': (0.1, 1.0),
    'clear_fraction': (0.1, 1.0),
    'clear_edge': (0.1, 1.0),
    'no_echo_range': (0.5, 5.0),
    'explained_weight': (0.0, 1.0),
    'echo_hold': (0.0, 2.0),
    'evidence_profile': None,
    'beam': None,
    'clear_on_max_reading': None,
}

#: Each rule's searched ranges (None: every choice); a rule's optional decay among them.
RULE_SPACES: dict[str, dict[str, Any]] = {
    'probabilistic': {'p_occ': (0.51, 0.95), 'p_free': (0.05, 0.49), 'decay': (0.7, 1.0)},
    'evidence': {'m_occ': (0.1, 0.95), 'm_emp': (0.1, 0.95), 'decay': (0.7, 1.0)},
    'fuzzy': {'k_occ': (0.1, 1.0), 'k_emp': (0.1, 1.0), 'union': None, 'weight': (0.05, 0.9),
              'decay': (0.7, 1.0)},
    'histogramic': {'cv_max': (3, 30), 'increment': (1, 6), 'decrement': (1, 4),
                    'decay': (0.7, 1.0)},
    'differential': {'speed': (0.05, 1.0), 'seq_length': (1, 8), 'forgetting': (0.7, 1.0)},
    'majority': {'memory': (3, 30), 'noise_th': (0, 8), 'saturation_th': (1, 20)},
    'markov': {'p_occ': (0.51, 0.95), 'p_free': (0.05, 0.49), 'transition': (0.0, 0.3)},
    'nav2': {'phi': (0.2, 3.0), 'inflate_cone': (0.0, 1.0), 'mark_threshold': (0.51, 0.95),
             'clear_threshold': (0.05, 0.49)},
}


def _dimension(name: str, kind: type, spec: Any, bounds: Any) -> Dimension:
    if kind is bool:
        return Dimension(name, bool, choices=(False, True))
    if kind is str:
        choices = tuple(bounds) if bounds else spec.choices
        bad = [c for c in choices if c not in spec.choices]
        if not choices or bad:
            raise ParamError(f'{name}: choices {list(choices)} are not allowed: expected some '
                             f'of {", ".join(spec.choices)}')
        return Dimension(name, str, choices=choices)
    if bounds is None or len(bounds) != 2:
        raise ParamError(f'{name}: expected [low, high] in the space, got {bounds!r}')
    low, high = bounds
    for value in (low, high):
        spec.check(name, kind(value), kind)       # inside the declared range
    if not low < high:
        raise ParamError(f'{name}: [{low}, {high}] is empty: expected low < high')
    return Dimension(name, kind, low=kind(low), high=kind(high))


def _specs(rule: str) -> dict[str, tuple[type, Any, Any]]:
    out = {}
    for short, (kind, default, spec) in SonarParams.specs().items():
        out[SonarParams.qualified(short)] = (kind, default, spec)
    params = rule_class(rule).Params
    for short, (kind, default, spec) in params.specs().items():
        out[params.qualified(short)] = (kind, default, spec)
    return out


def default_space(rule: str) -> list[Dimension]:
    """Give the dimensions searched for ``rule``: the sonar model's and the rule's."""
    specs = _specs(rule)
    wanted = {f'sonar.{k}': v for k, v in SONAR_SPACE.items()}
    if rule_class(rule).sensor != 'cone':
        wanted = {}             # nav2 has its own sensor model (its parameters are the rule's)
    wanted.update({f'{rule}.{k}': v for k, v in RULE_SPACES.get(rule, {}).items()})
    return [_dimension(name, specs[name][0], specs[name][2], bounds)
            for name, bounds in wanted.items()]


def load_space(path: str, rule: str) -> list[Dimension]:
    """
    Read a space file: YAML mapping node parameter names to a range or choices.

    ``sonar.arc_width: [0.05, 0.3]`` (a number range), ``sonar.beam: [cone]``
    (choices of a string), ``sonar.echo_hold: null`` (not searched). Names of
    other rules are skipped (one file may serve ``--rule all``); a ``default:
    false`` key starts from an empty space instead of the default one.

    :raises ParamError: for a file that cannot be read, or a bad name or range.
    """
    import yaml
    try:
        with open(path, encoding='utf-8') as stream:
            loaded = yaml.safe_load(stream) or {}
    except (OSError, yaml.YAMLError) as error:
        raise ParamError(f'--space {path}: cannot read it: {error}') from None
    if not isinstance(loaded, dict):
        raise ParamError(f'--space {path}: expected a mapping of parameter names to ranges')
    loaded = dict(loaded)
    start = loaded.pop('default', True)
    space = {d.name: d for d in default_space(rule)} if start else {}
    specs = _specs(rule)
    from dyngrid_ros.core.rules import RULES
    for name, bounds in loaded.items():
        prefix = name.partition('.')[0]
        if prefix in RULES and prefix != rule:
            continue
        if name not in specs:
            raise ParamError(f'--space {path}: {name!r} is not a parameter of the sonar model '
                             f'or of rule {rule}: known are {", ".join(specs)}')
        if bounds is None:
            space.pop(name, None)
            continue
        kind, _, spec = specs[name]
        if kind is bool:
            space[name] = Dimension(name, bool, choices=tuple(bool(b) for b in bounds))
            continue
        space[name] = _dimension(name, kind, spec, bounds)
    return list(space.values())


def default_values(config: MapperConfig, space: Sequence[Dimension]) -> dict[str, Any]:
    """Give the values ``config`` holds for the space, clipped into its ranges."""
    values = config.to_parameters()
    out = {}
    for dim in space:
        value = values[dim.name]
        if dim.choices:
            out[dim.name] = value if value in dim.choices else dim.choices[0]
        else:
            out[dim.name] = dim.kind(min(max(value, dim.low), dim.high))
    return out


def sample_values(space: Sequence[Dimension], rng: np.random.Generator) -> dict[str, Any]:
    """Draw one point of the space uniformly (for the study; the calibrator uses Optuna)."""
    out: dict[str, Any] = {}
    for dim in space:
        if dim.choices:
            out[dim.name] = dim.choices[int(rng.integers(len(dim.choices)))]
        elif dim.kind is int:
            out[dim.name] = int(rng.integers(int(dim.low), int(dim.high) + 1))
        else:
            out[dim.name] = float(rng.uniform(dim.low, dim.high))
    return out


def apply_values(config: MapperConfig, values: Mapping[str, Any]) -> MapperConfig:
    """Give ``config`` with the node parameters ``values`` set (validated)."""
    return MapperConfig.from_parameters(dict(values), base=config)


# -- agreement --------------------------------------------------------------------


def _ranks(values: Sequence[float]) -> np.ndarray:
    a = np.asarray(values, float)
    order = np.argsort(a, kind='mergesort')
    ranks = np.empty(a.size)
    ranks[order] = np.arange(a.size)
    for value in np.unique(a):          # ties take their mean rank
        tie = a == value
        ranks[tie] = ranks[tie].mean()
    return ranks


def spearman(a: Sequence[float], b: Sequence[float]) -> float:
    """Spearman's rank correlation of two sequences (ties share their mean rank)."""
    ra, rb = _ranks(a), _ranks(b)
    ra -= ra.mean()
    rb -= rb.mean()
    den = math.sqrt(float(ra @ ra) * float(rb @ rb))
    return float(ra @ rb) / den if den else 0.0


def truth_score(truth: Mapping[str, Any]) -> float:
    """
    Give one number for a map's ground-truth quality (higher is better), for ranking.

    ``face_coverage * occupied_precision * (1 - face_false_free) ** 2``: the
    visible faces shown occupied (those the map leaves unknown count as
    missed, so hiding does not pay), times the cells shown occupied that are
    (so showing everything occupied does not pay), times, twice, the known
    visible faces not shown free (the error an avoidance node drives into).
    """
    coverage = truth.get('face_coverage') or 0.0
    precision = truth.get('occupied_precision') or 0.0
    false_free = truth.get('face_false_free') or 0.0
    return coverage * precision * (1.0 - false_free) ** 2


def evaluate(messages: Iterable[tuple[str, int, Any]], config: MapperConfig, plan: Any,
             spans_ns: Sequence[tuple[int, int]], *, truth: bool = False,
             name: str = OBJECTIVE, cache: ReplayCache | None = None,
             likelihood: bool = True) -> list[Figures]:
    """
    Replay ``messages`` once through ``config`` and score each span of ``spans_ns``.

    The replay runs up to the last span's end. ``cache``: the log's
    :class:`ReplayCache`, for many replays of one log; without ``likelihood``
    the forward model's likelihood is left out (None), when objective ``name``
    does not take it.
    """
    from dyngrid_ros.data_io.replay import replay_messages
    end = max(s[1] for s in spans_ns)
    scorers = [SpanScorer(span, truth=truth, cache=cache, likelihood=likelihood)
               for span in spans_ns]
    kept = (m for m in messages if m[1] < end)
    for frame in replay_messages(kept, config, plan=plan, readings=True):
        for scorer in scorers:
            scorer.add(frame)
    return [s.result(name) for s in scorers]


def evaluate_all(messages: Iterable[tuple[str, int, Any]], config: MapperConfig, plan: Any,
                 span_ns: tuple[int, int], *, cache: ReplayCache | None = None
                 ) -> tuple[dict[str, float | None], Figures]:
    """Replay once and give every objective of :data:`OBJECTIVES` and the span's figures."""
    from dyngrid_ros.data_io.replay import replay_messages
    scorer = SpanScorer(span_ns, truth=True, cone=True, cache=cache)
    for frame in replay_messages((m for m in messages if m[1] < span_ns[1]), config, plan=plan,
                                 readings=True):
        scorer.add(frame)
    echo, axis, forward = scorer.echo.result(), scorer.axis.result(), scorer.forward.result()
    found = {name: objective(echo, axis, forward, name) for name in OBJECTIVES}
    found['likelihood_cone'] = scorer.cone.result().log_likelihood
    found['likelihood_rays'] = scorer.rays.result().log_likelihood
    return (found,
            scorer.result())


@dataclass
class StudyRow:
    """One parameter set of the objective study: its objectives and ground truth."""

    scene: str
    values: dict[str, Any]
    objectives: dict[str, float | None] = field(default_factory=dict)
    truth: dict[str, Any] = field(default_factory=dict)
