"""
Sonar physics that matter for grids, and the Pioneer firmware's firing schedule.

A transducer's reading is the cone's first return: of all rays across the
cone (one per degree), the nearest surface that sends an echo back strong
enough to pass the receiver's threshold. Two kinds of echo:

- **Specular** (every surface). A smooth surface sends the sound back only
  when the ray meets it within the critical angle of its normal; a ray that
  meets it more obliquely is reflected away, so a wall seen at a steep angle
  is missed and the reading comes from a farther surface in the cone, from
  the wall the axis ray is mirrored onto (multipath: the reading is the
  length of the folded path), from a corner that mirrors it twice back
  towards the transducer, or is no echo at all. This is the model of Kuc &
  Siegel (1987) and of Leonard & Durrant-Whyte (1992), who show that a
  smooth wall answers a sonar only near its normal.
- **Diffuse** (surfaces with ``roughness`` > 0, see :mod:`~dyngrid_ros.sim.world`).
  Painted plaster, door frames and skirting boards scatter part of the sound
  back at any incidence. A ray's mean echo strength, in units of the
  receiver's threshold, is (:meth:`SonarModel.diffuse_strength`)

      backscatter · roughness · 2^(-(θ/beam_width)²) · cos(α)^diffuse_exponent
      · max(d, gain_range)^(-range_exponent) · 10^(-absorption · d / 10)

  with θ the ray's angle off the acoustic axis (the beam pattern: energy
  falls off the axis), α its angle from the surface's normal and d the
  range. Each ray's echo fades at random (exponentially distributed
  intensity, the Rayleigh-amplitude speckle of a rough surface: Beckmann &
  Spizzichino 1963); the ray echoes when strength · fading ≥ 1.

On top of that: range noise growing with range, echoes lost at random, and
occasional spurious short echoes (crosstalk between transducers firing
together). Readings follow REP 117: no echo is +inf, an object closer than
``min_range`` is -inf.

Which effect gives which share, in the calibrated ``corridor`` scene (walls
of roughness 1; the real Pioneer corridor log, 2.15 m wide, 0.45 m/s):

- 90° and -90° (the side walls head on, 0.9-1 m): specular; their few
  no-echo readings are the door's gap, the junction and random losses.
- ±50° (the axis 40° off the wall's normal, beyond the critical angle: the
  specular model alone lost 75-79 % of them): the diffuse echo near the axis
  passes the threshold in nearly every reading; the share is set by the
  roughness and ``backscatter`` against the incidence angle.
- ±30° (60° incidence at the axis, 1.6-2 m): diffuse; where in the cone the
  first return passes (and so the median range) is set by the beam width
  against the range law: near-edge rays are nearer but weaker.
- ±10° (the axis meets the wall beyond the 5 m maximum): only the cone's
  outer half reaches the wall, at 65-75° incidence and 2.5-4 m, where the
  beam has fallen to a fifth or less: these are the marginal readings, and
  their no-echo share (7-11 %) is the beam width against the incidence angle
  and range.

Where each constant comes from:

- ``fov`` (30°), ``min_range``, ``max_range``: the Pioneer 3's sonar, as in
  :mod:`dyngrid_ros.core.ring`; :data:`FIRING_PERIOD_NS` the Pioneer firmware's
  40 ms slot.
- ``critical_angle`` (22°, ±20 %), the noise, ``p_lost``, ``p_crosstalk``:
  chosen by hand when the simulator was written, not measured; the specular
  rule is the cited papers', the numbers are not theirs.
- ``diffuse_exponent`` = 2: Lambert's cosine law (Lambert 1760), once for
  the sound reaching the surface and once for the sound scattered back; not
  fitted.
- ``beam_width`` (9°, the angle off the axis where the two-way strength has
  halved): a Gaussian main lobe, the smooth approximation of the circular
  piston's main lobe that Kuc & Siegel (1987) use for the Polaroid
  transducer; the value is **fitted**.
- ``range_exponent`` (-4.2: the strength *grows* with range) and
  ``gain_range`` (1 m): the Polaroid 6500 ranging module raises its receiver
  gain in steps through the listening window, more than making up for the
  spreading loss of a diffuse echo; the exponent is **fitted**, ``gain_range``
  (below it the gain is taken as flat, so near obstacles keep their echo)
  chosen, not fitted.
- ``absorption`` (4 dB per metre of range): **fitted**; of the order of the
  air's absorption of 50 kHz sound over the two-way path (ISO 9613-1).
- ``backscatter`` (1.5): **fitted**.

How the fitted constants were fitted: Nelder-Mead on ``beam_width``,
``backscatter``, ``range_exponent``, ``absorption`` (``diffuse_exponent`` held
at Lambert's 2), over a 120 s ``corridor`` run (seed 0) with
``sonar_physics.fire`` directly, minimising the largest of |simulated - real
no-echo share| / 5 points and |simulated / real median - 1| / 25 % over the
eight front transducers in the real log, then rounded
(and ``backscatter`` retuned on fresh readings only, as the real table counts
them: a reading equal to the same transducer's previous one is left out). The
result is 0.94-0.96 of the allowed error for seeds 0-2; the binding
transducers are 30° (the real median 2.27 m, the simulated 1.73 m) and 10°
(2.68 m, 3.2 m), which no single straight-corridor geometry
serves both: the real log's left/right asymmetry (2.27 m against 1.67 m at
±30°) is not a lateral offset, and the simulated robot keeps 0.05 m right of
the centre line both ways as a compromise.

References: R. Kuc and M. W. Siegel, "Physically based simulation model for
acoustic sensor robot navigation", IEEE Trans. PAMI 9(6), 1987. J. J.
Leonard and H. F. Durrant-Whyte, *Directed Sonar Sensing for Mobile Robot
Navigation*, Kluwer, 1992. P. Beckmann and A. Spizzichino, *The Scattering of
Electromagnetic Waves from Rough Surfaces*, Pergamon, 1963. J. H. Lambert,
*Photometria*, 1760. ISO 9613-1:1993, *Acoustics - Attenuation of sound
during propagation outdoors - Part 1: Calculation of the absorption of sound
by the atmosphere*.
"""

from __future__ import annotations

from dataclasses import dataclass
import math
from typing import Sequence

from dyngrid_ros.core.ring import PIONEER_FOV, PIONEER_MAX_RANGE, PIONEER_MIN_RANGE, SensorPose
from dyngrid_ros.sim.robot import Trajectory
from dyngrid_ros.sim.world import cast_rays, World
import numpy as np

__all__ = ['FIRING_PERIOD_NS', 'SonarModel', 'fire', 'firing_schedule']

#: The firmware fires one transducer of each array every 40 ms.
FIRING_PERIOD_NS = 40_000_000


@dataclass(frozen=True)
class SonarModel:
    """
    The physical model of one transducer; defaults are a Pioneer 3's.

    ``critical_angle`` (rad) is the largest angle from a surface's normal at
    which it still echoes, varied per reading by ±``critical_jitter`` (a
    fraction); ``noise_sigma`` + ``noise_rel`` · r is the standard deviation of
    the range noise (m); ``p_lost`` and ``p_crosstalk`` are per-reading
    probabilities; ``n_rays`` = 0 casts one ray per degree of the cone.
    ``beam_width`` (rad), ``backscatter``, ``diffuse_exponent``,
    ``range_exponent``, ``gain_range`` (m) and ``absorption`` (dB per metre
    of range) shape the diffuse echo of rough surfaces (module docstring).
    """

    fov: float = PIONEER_FOV
    min_range: float = PIONEER_MIN_RANGE
    max_range: float = PIONEER_MAX_RANGE
    critical_angle: float = math.radians(22.0)
    critical_jitter: float = 0.2
    noise_sigma: float = 0.005
    noise_rel: float = 0.01
    p_lost: float = 0.005
    p_crosstalk: float = 0.01
    multipath: bool = True
    quantum: float = 0.001
    n_rays: int = 0
    beam_width: float = math.radians(9.0)
    backscatter: float = 1.5
    diffuse_exponent: float = 2.0
    range_exponent: float = -4.2
    absorption: float = 4.0
    gain_range: float = 1.0

    def __post_init__(self) -> None:
        checks = [
            ('fov', self.fov, 0.0 < self.fov < math.pi, '(0, pi)'),
            ('min_range', self.min_range, 0.0 <= self.min_range < self.max_range,
             '[0, max_range)'),
            ('max_range', self.max_range, math.isfinite(self.max_range), 'finite'),
            ('critical_angle', self.critical_angle, 0.0 < self.critical_angle <= math.pi / 2,
             '(0, pi/2]'),
            ('critical_jitter', self.critical_jitter, 0.0 <= self.critical_jitter < 1.0,
             '[0, 1)'),
            ('noise_sigma', self.noise_sigma, self.noise_sigma >= 0.0, '>= 0'),
            ('noise_rel', self.noise_rel, self.noise_rel >= 0.0, '>= 0'),
            ('p_lost', self.p_lost, 0.0 <= self.p_lost <= 1.0, '[0, 1]'),
            ('p_crosstalk', self.p_crosstalk, 0.0 <= self.p_crosstalk <= 1.0, '[0, 1]'),
            ('quantum', self.quantum, self.quantum >= 0.0, '>= 0'),
            ('n_rays', self.n_rays, self.n_rays >= 0, '>= 0'),
            ('beam_width', self.beam_width, 0.0 < self.beam_width <= math.pi, '(0, pi]'),
            ('backscatter', self.backscatter, 0.0 <= self.backscatter < math.inf, '[0, inf)'),
            ('diffuse_exponent', self.diffuse_exponent,
             0.0 <= self.diffuse_exponent <= 100.0, '[0, 100]'),
            ('range_exponent', self.range_exponent, -10.0 <= self.range_exponent <= 10.0,
             '[-10, 10]'),
            ('absorption', self.absorption, 0.0 <= self.absorption <= 100.0, '[0, 100]'),
            ('gain_range', self.gain_range, 0.0 < self.gain_range <= self.max_range,
             '(0, max_range]'),
        ]
        for name, value, ok, allowed in checks:
            if not ok:
                raise ValueError(f'sonar model {name} = {value} is out of range {allowed}')

    @property
    def rays(self) -> int:
        """Rays cast across the cone (odd, so one lies on the axis)."""
        n = self.n_rays or max(5, int(math.ceil(math.degrees(self.fov))) + 1)
        return n | 1

    def sigma(self, r: np.ndarray) -> np.ndarray:
        return self.noise_sigma + self.noise_rel * r

    def diffuse_strength(self, roughness: np.ndarray, off_axis: np.ndarray,
                         cos_incidence: np.ndarray, distance: np.ndarray) -> np.ndarray:
        """
        Return the mean strength of a rough surface's diffuse echo, in receiver thresholds.

        ``off_axis`` is the ray's angle from the acoustic axis (rad),
        ``cos_incidence`` the cosine of its angle from the surface's normal and
        ``distance`` the range (m); see the module docstring for the terms.
        """
        with np.errstate(divide='ignore', invalid='ignore'):
            beam = np.exp2(-np.square(off_axis / self.beam_width))
            spread = (np.power(np.maximum(distance, self.gain_range), -self.range_exponent)
                      * np.power(10.0, -0.1 * self.absorption * distance))
            strength = (self.backscatter * roughness * beam
                        * np.power(cos_incidence, self.diffuse_exponent) * spread)
        return np.where(np.isfinite(distance), strength, 0.0)


def firing_schedule(duration_ns: int, *, n_sensors: int = 16, array_size: int = 8,
                    period_ns: int = FIRING_PERIOD_NS, offset_ns: int = 5_000_000
                    ) -> tuple[np.ndarray, np.ndarray]:
    """
    Return the firmware's schedule: each array fires its next transducer every period.

    The ring is split into arrays of ``array_size`` (front 0-7, rear 8-15 on a
    Pioneer) that fire at the same time; within an array the transducers fire
    in order. ``offset_ns`` moves the first slot off the odometry instants.

    :returns: ``(times_ns (K,), sensors (K, n_arrays))``.
    """
    n_arrays = max(1, -(-n_sensors // array_size))
    k = np.arange(max(0, (int(duration_ns) - offset_ns + period_ns - 1) // period_ns),
                  dtype=np.int64)
    k = k[offset_ns + k * period_ns < duration_ns]
    sensors = np.array([a * array_size + k % array_size for a in range(n_arrays)]).T
    sensors = np.where(sensors < n_sensors, sensors, -1)
    return offset_ns + k * period_ns, sensors.reshape(-1, n_arrays)


def _sensor_poses(truth: Trajectory, t: np.ndarray, ring: Sequence[SensorPose],
                  sensors: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    x, y, yaw = truth.at(t)
    table = np.asarray(ring, dtype=float)[sensors]            # (K, S, 3)
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    sx = x[:, None] + c * table[..., 0] - s * table[..., 1]
    sy = y[:, None] + s * table[..., 0] + c * table[..., 1]
    return sx, sy, yaw[:, None] + table[..., 2]


def _multipath(first: np.ndarray, dist: np.ndarray, critical: np.ndarray, half: float,
               ox: np.ndarray, oy: np.ndarray, dx: np.ndarray, dy: np.ndarray, nx: np.ndarray,
               ny: np.ndarray, segments: np.ndarray, discs: np.ndarray,
               model: SonarModel) -> None:
    """
    Give the readings without a direct echo the folded path of their axis ray, in ``first``.

    ``first`` and ``critical`` are (K, S), ``dist`` (K, S, N) the rays'
    distances, the others (K, S * N) per ray (origin, direction, the normal
    of the surface met). Sets ``first`` in place.
    """
    n = dist.shape[-1]
    # The axis ray, mirrored by the surface it met, may find a surface that
    # sends the sound back the same way: the reading is the folded path.
    axis = n // 2
    d1 = dist[..., axis]
    todo = ~np.isfinite(first) & np.isfinite(d1) & (d1 < model.max_range)
    if not todo.any():
        return
    kk, ss = np.nonzero(todo)
    col = ss * n + axis
    rdx, rdy = dx[kk, col], dy[kk, col]
    mnx, mny = nx[kk, col], ny[kk, col]
    dot = rdx * mnx + rdy * mny
    bdx, bdy = rdx - 2 * dot * mnx, rdy - 2 * dot * mny
    px = ox[kk, col] + d1[kk, ss] * rdx + 1e-6 * bdx
    py = oy[kk, col] + d1[kk, ss] * rdy + 1e-6 * bdy
    d2, c2, n2x, n2y = cast_rays(px[:, None], py[:, None], bdx[:, None],
                                 bdy[:, None], segments[kk], discs[kk])
    d2, n2x, n2y = d2[:, 0], n2x[:, 0], n2y[:, 0]
    cos_critical = np.cos(np.minimum(critical[kk, ss], math.pi / 2))
    back = c2[:, 0] >= cos_critical
    folded = np.where(back, d1[kk, ss] + d2, np.inf)
    # A corner: mirrored twice, the sound comes back parallel to the axis
    # (a retroreflector). The transducer hears it when the returning ray
    # passes within the cone's reach of it (for a square corner: when the
    # corner's apex is in the cone); the range is half the path.
    dot2 = bdx * n2x + bdy * n2y
    cdx, cdy = bdx - 2 * dot2 * n2x, bdy - 2 * dot2 * n2y
    with np.errstate(invalid='ignore'):
        qx, qy = px + d2 * bdx, py + d2 * bdy
        hx, hy = ox[kk, col] - qx, oy[kk, col] - qy
        home = hx * cdx + hy * cdy
        offset = np.abs(hx * cdy - hy * cdx)
        corner_range = 0.5 * (d1[kk, ss] + d2 + home)
        corner = (~back & np.isfinite(d2) & (-(cdx * rdx + cdy * rdy) >= cos_critical)
                  & (home > 0) & (offset <= 2 * corner_range * math.sin(half)))
    folded = np.where(corner, corner_range, folded)
    first[kk, ss] = folded


def fire(world: World, truth: Trajectory, ring: Sequence[SensorPose], t: np.ndarray,
         sensors: np.ndarray, model: SonarModel, rng: np.random.Generator) -> np.ndarray:
    """
    Simulate the readings of ``sensors`` (K, S) fired at instants ``t`` (K,) seconds.

    The robot's true pose at each instant places the transducers; all rays of
    all transducers of the batch are cast at once.

    :returns: ranges (K, S) in metres, +inf for no echo, -inf for too close.
    """
    t = np.asarray(t, dtype=float)
    k, s = sensors.shape
    n = model.rays
    sx, sy, syaw = _sensor_poses(truth, t, ring, np.clip(sensors, 0, None))
    half = model.fov / 2
    offsets = np.linspace(-half, half, n)
    angle = (syaw[..., None] + offsets).reshape(k, s * n)
    ox = np.repeat(sx, n, axis=1)
    oy = np.repeat(sy, n, axis=1)
    dx, dy = np.cos(angle), np.sin(angle)
    segments = world.segments_at(t)
    discs = world.discs_at(t)
    dist, cos_inc, nx, ny, hit = cast_rays(ox, oy, dx, dy, segments, discs, index=True)
    dist = dist.reshape(k, s, n)
    cos_inc = cos_inc.reshape(k, s, n)

    # Random draws of a fixed shape, so a seed gives the same run whatever happens.
    jitter = rng.uniform(-1.0, 1.0, (k, s))
    lost = rng.random((k, s)) < model.p_lost
    crosstalk = rng.random((k, s)) < model.p_crosstalk
    spurious = rng.random((k, s))
    noise = rng.standard_normal((k, s))

    critical = model.critical_angle * (1.0 + model.critical_jitter * jitter)
    echoes = cos_inc >= np.cos(np.minimum(critical, math.pi / 2))[..., None]
    if world.rough and model.backscatter > 0:
        # Drawn only in a world with rough surfaces: a smooth world's run is the
        # same as before they existed, draw for draw.
        fading = rng.exponential(1.0, (k, s, n))
        roughness = np.where(hit >= 0, world.roughness[np.maximum(hit, 0)], 0.0)
        strength = model.diffuse_strength(roughness.reshape(k, s, n), offsets, cos_inc, dist)
        echoes |= strength * fading >= 1.0
    first = np.where(echoes, dist, np.inf).min(axis=-1)

    if model.multipath:
        _multipath(first, dist, critical, half, ox, oy, dx, dy, nx.reshape(k, s * n),
                   ny.reshape(k, s * n), segments, discs, model)

    r = first + model.sigma(np.where(np.isfinite(first), first, 0.0)) * noise
    r = np.where(lost, np.inf, r)
    short = model.min_range + spurious * (np.minimum(r, model.max_range) - model.min_range)
    r = np.where(crosstalk & (r > model.min_range), short, r)
    if model.quantum > 0:
        finite = np.isfinite(r)
        r[finite] = np.round(r[finite] / model.quantum) * model.quantum
    r = np.where(r >= model.max_range, np.inf, r)
    r = np.where(r < model.min_range, -np.inf, r)
    return r
