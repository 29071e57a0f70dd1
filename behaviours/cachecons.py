"""CACHECONS: cache consensus (paper section 2.6, Fig. 5b; REFERENCE section 4).

Each robot remembers a cache point per colour (in the arena frame) and the
size of the cluster it last saw there.  A puck it picks up is taken home to
its cache (HOMING, with VFH+); after the deposit it drives away (EXILE).
Whenever it sees a cluster larger than it remembers, it may adopt that
cluster's centroid as its new cache point: the swarm comes to agree on one
cache per colour without communication.

Variants, all parameters:

* cache selection ``relative`` (accept a cluster larger than remembered,
  default), ``prob_absolute`` (``(s/(k+s))^2``) or ``prob_relative``
  (``(d/(k+d))^2`` for ``d = s - remembered``; fixes the original's bug 3:
  ``d <= 0`` never accepts);
* cache separation ``ignore`` (CacheCons_Ignore), ``nullify_old``,
  ``accept_isolated`` or ``accept_larger`` (default; 50 cm);
* forgetting: erase all caches with probability ``forget_prob`` per step, or
  every ``forget_period_steps`` steps (the supplementary material's variant
  for shifted clusters);
* informed: the first ``n_informed`` robots get caches preset on a circle of
  diameter ``informed_circle_fraction`` of the arena width, for any number of
  colours (the original handled only 2 and always used the 1.87 m width), and
  never reassign them.

Fixes of the original's bugs (REFERENCE section 8) that touch this behaviour:
bug 1 (cluster threshold 9.45 cm, not 1.5 cm), bug 3 (above), bug 8 (a pick-up
is refused when any puck of the chosen puck's cluster lies in the cache, not
only the chosen puck).
"""

from __future__ import annotations

import enum
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np

from behaviours.base import BehaviourReport, FSMBehaviour, FSMMemory, Handler, always, register
from behaviours.common import (
    cluster_near_point,
    filter_clusters,
    pickup_puck,
    steer_towards,
    to_robot,
    to_world,
    track_puck,
    wander,
    wrap_angle,
)
from behaviours.contract import Command, Observation
from behaviours.deneubourg import (
    absolute_cache_probability,
    pick_up_probability,
    relative_cache_probability,
)
from behaviours.movement import BACKUP, PUSH, approach_command, spit_out_command
from behaviours.vfh import VFHParams, VFHPlus
from visionmap.clusters import LINK_DISTANCE_M, smallest_cluster
from visionmap.types import Cluster, LocalMap

SELECTIONS = ("relative", "prob_absolute", "prob_relative")
SEPARATIONS = ("ignore", "nullify_old", "accept_isolated", "accept_larger")
CANDIDATES = ("largest_overall", "largest_per_colour")
INFORMED_SIZE = 1000.0


class CacheConsState(enum.Enum):
    PU_SCAN = enum.auto()
    PU_TARGET = enum.auto()
    HOMING = enum.auto()
    DE_PUSH = enum.auto()
    DE_BACKUP = enum.auto()
    EXILE = enum.auto()
    SPIT_OUT = enum.auto()


@dataclass(frozen=True)
class CacheConsParams:
    """Parameters of CACHECONS.

    Attributes
    ----------
    k1 : float
        Deneubourg pick-up constant.
    selection : {"relative", "prob_absolute", "prob_relative"}
    k_absolute, k_relative : float
        Constants of the probabilistic selections (40 and 8).
    separation : {"ignore", "nullify_old", "accept_isolated", "accept_larger"}
    separation_m : float
        Minimum distance between caches of different colours (50 cm).
    candidate : {"largest_overall", "largest_per_colour"}
        ``largest_overall`` considers L, the largest cluster in view of any
        colour, as the paper says; ``largest_per_colour`` considers the
        largest of every colour, as the original code did.
    cache_threshold_m : float
        A cluster is the cache cluster when one of its pucks lies this close to
        the cache point (the link distance).
    forget_prob : float
        Per-step probability of erasing all caches (0: never).
    forget_period_steps : int
        Erase all caches every this many steps (0: never).
    n_informed : int
        The first this many robots are informed.
    informed_circle_fraction : float
        Diameter of the informed caches' circle, as a fraction of the arena width.
    pu_target_steps, push_steps, backup_steps, exile_steps, spit_out_steps : int
        20, 1, 5, 20 and 10 steps.
    wander_sigma_rad, vfh_turn_gain : float
    """

    k1: float = 1.0
    selection: str = "relative"
    k_absolute: float = 40.0
    k_relative: float = 8.0
    separation: str = "accept_larger"
    separation_m: float = 0.5
    candidate: str = "largest_overall"
    cache_threshold_m: float = LINK_DISTANCE_M
    forget_prob: float = 0.0
    forget_period_steps: int = 0
    n_informed: int = 0
    informed_circle_fraction: float = 6.0 / 8.0
    pu_target_steps: int = 20
    push_steps: int = 1
    backup_steps: int = 5
    exile_steps: int = 20
    spit_out_steps: int = 10
    wander_sigma_rad: float = 0.5
    vfh_turn_gain: float = 1.0

    def __post_init__(self) -> None:
        for k, allowed in (
            ("selection", SELECTIONS),
            ("separation", SEPARATIONS),
            ("candidate", CANDIDATES),
        ):
            if getattr(self, k) not in allowed:
                raise ValueError(f"{k}: must be one of {list(allowed)}, got {getattr(self, k)!r}")
        for k in ("pu_target_steps", "push_steps", "backup_steps", "exile_steps", "spit_out_steps"):
            if getattr(self, k) < 1:
                raise ValueError(f"{k}: must be >= 1, got {getattr(self, k)}")
        if not 0.0 <= self.forget_prob <= 1.0:
            raise ValueError(f"forget_prob: must be in [0, 1], got {self.forget_prob}")
        if self.forget_period_steps < 0:
            raise ValueError(f"forget_period_steps: must be >= 0, got {self.forget_period_steps}")
        if self.n_informed < 0:
            raise ValueError(f"n_informed: must be >= 0, got {self.n_informed}")
        if not 0 < self.informed_circle_fraction < 1:
            raise ValueError(
                f"informed_circle_fraction: must be in (0, 1), got {self.informed_circle_fraction}"
            )
        if self.separation_m < 0 or self.cache_threshold_m <= 0:
            raise ValueError("separation_m must be >= 0 and cache_threshold_m > 0")
        if self.k1 == 0 or self.k_absolute == 0 or self.k_relative == 0:
            raise ValueError("k1, k_absolute and k_relative: must be non-zero")


Pose = tuple[float, float, float]


@dataclass
class CacheConsMemory(FSMMemory):
    """CACHECONS' memory: the state and its timer, the caches and the targets.

    Attributes
    ----------
    caches_m : list of (x, y) or None
        Cache point per colour, arena frame; None where the robot has none.
    sizes : list of float
        Remembered cache size per colour (0 where none).
    informed : bool
        The caches are preset and never change (nor are they forgotten).
    target_xy_m : (x, y) or None
        The tracked pick-up puck, robot frame.
    target_colour : int or None
        Its colour index.
    home_colour : int or None
        The colour last taken home: the deposit states and EXILE watch its cache.
    """

    caches_m: list[tuple[float, float] | None] = field(default_factory=list)
    sizes: list[float] = field(default_factory=list)
    informed: bool = False
    target_xy_m: tuple[float, float] | None = None
    target_colour: int | None = None
    home_colour: int | None = None


class CacheConsView(NamedTuple):
    """What CACHECONS' handlers read in one step (made by :meth:`CacheCons.prepare`).

    Attributes
    ----------
    lm : LocalMap
        This step's local map, with every cluster (the raw clusters).
    pose : (x, y, theta)
        The robot's pose, arena frame.
    carried : int or None
        Colour index of the carried puck; None when carrying nothing (or a
        colour the robot does not know).
    clusters_with_cache : list of Cluster
        The clusters of colours that have a cache (REFERENCE section 4, step 5):
        the only ones it may pick up from.
    """

    lm: LocalMap
    pose: Pose
    carried: int | None
    clusters_with_cache: list[Cluster]


def informed_caches(
    n_colours: int, arena_width_m: float, fraction: float
) -> list[tuple[float, float]]:
    """Preset cache points: evenly spaced on a circle of diameter ``fraction * arena_width_m``,
    colour 0 at 45 degrees (for 2 colours: 45 and 225 degrees, as the original)."""
    r = 0.5 * fraction * arena_width_m
    return [
        (
            r * math.cos(math.radians(45.0) + 2 * math.pi * k / n_colours),
            r * math.sin(math.radians(45.0) + 2 * math.pi * k / n_colours),
        )
        for k in range(n_colours)
    ]


def largest_overall(clusters: Sequence[Cluster]) -> Cluster:
    """L, the largest of ``clusters`` (not empty); ties go to the smaller ``|centroid y|``,
    then to the first.

    The same as ``max(clusters, key=lambda c: (c.size, -abs(c.centroid_m[1])))``, as
    one loop without a key tuple per cluster: every robot asks every step, and at 64
    robots in view of one another the key function and its tuples cost several
    microseconds (``tests/test_fast_paths.py`` checks it against that ``max``).
    """
    best = clusters[0]
    best_size, best_ay = best.size, abs(best.centroid_m[1])
    for c in clusters[1:]:
        size = c.size
        if size > best_size or (size == best_size and abs(c.centroid_m[1]) < best_ay):
            best, best_size, best_ay = c, size, abs(c.centroid_m[1])
    return best


@register("cachecons")
class CacheCons(FSMBehaviour[CacheConsView]):
    """The CACHECONS finite-state machine.

    Each step (REFERENCE section 4): :meth:`prepare` does the bookkeeping every
    state shares (forget, memory, candidate cache, the clusters with a cache);
    then :meth:`forced_state` (carrying a colour with no cache spits it out) or
    the state's exit rules; then the state's motion.
    """

    params: CacheConsParams
    mem: CacheConsMemory
    Params = CacheConsParams
    State = CacheConsState

    def reset(self) -> None:
        n = self.context.n_colours
        p = self.params
        informed = self.context.robot_index < p.n_informed
        if informed:
            caches: list[tuple[float, float] | None] = list(
                informed_caches(n, self.context.arena_width_m, p.informed_circle_fraction)
            )
            sizes = [INFORMED_SIZE] * n
        else:
            caches = [None] * n
            sizes = [0.0] * n
        self.mem = CacheConsMemory(
            state=CacheConsState.PU_SCAN, caches_m=caches, sizes=sizes, informed=informed
        )
        self.vfh = VFHPlus(VFHParams(turn_gain=p.vfh_turn_gain))

    def report(self) -> BehaviourReport:
        caches = self.mem.caches_m
        pts = np.array([c if c is not None else (np.nan, np.nan) for c in caches], float)
        sizes = np.array(
            [s if c is not None else np.nan for c, s in zip(caches, self.mem.sizes, strict=True)],
            float,
        )
        return BehaviourReport(
            state=self.mem.state.name, cache_points_m=pts.reshape(-1, 2), cache_sizes=sizes
        )

    # ------------------------------------------------------ bookkeeping (steps 1-5)
    def prepare(self, observation: Observation, rng: np.random.Generator) -> CacheConsView | None:
        """Steps 1-5 of REFERENCE section 4, which every state shares."""
        lm = observation.local_map
        pose = observation.pose_m_rad  # step 1
        if lm is None or pose is None:
            return None  # with no pose the robot stops, as in the original
        self._forget(observation.step, rng)  # step 2
        self._update_memory(lm, pose)  # step 3
        self._consider(lm, pose, rng)  # step 4
        colours = self.context.colours
        carried = colours.index(lm.carried) if lm.carried in colours else None
        caches = self.mem.caches_m
        with_cache = [c for c in lm.clusters if caches[c.colour_index] is not None]  # step 5
        return CacheConsView(lm, pose, carried, with_cache)

    def _forget(self, step: int, rng: np.random.Generator) -> None:
        p, m = self.params, self.mem
        if m.informed:
            return
        erase = False
        if p.forget_prob > 0 and rng.random() < p.forget_prob:
            erase = True
        if p.forget_period_steps > 0 and step > 0 and step % p.forget_period_steps == 0:
            erase = True
        if erase:
            n = self.context.n_colours
            m.caches_m = [None] * n
            m.sizes = [0.0] * n

    def _update_memory(self, lm: LocalMap, pose: Pose) -> None:
        """Equation 5: m_j = max(m_j, size(C_j)) for every colour whose cache cluster is in view."""
        m, p = self.mem, self.params
        if not lm.clusters:
            return  # nothing in view can be a cache cluster
        for k, cp in enumerate(m.caches_m):
            if cp is None:
                continue
            c = cluster_near_point(lm, pose, self.context.colours[k], cp, p.cache_threshold_m)
            if c is not None:
                m.sizes[k] = max(m.sizes[k], float(c.size))

    def _candidates(self, lm: LocalMap) -> list[Cluster]:
        if not lm.clusters:
            return []
        if self.params.candidate == "largest_overall":
            return [largest_overall(lm.clusters)]
        out: dict[int, Cluster] = {}
        for c in lm.clusters:
            b = out.get(c.colour_index)
            if b is None or c.size > b.size:
                out[c.colour_index] = c
        return [out[k] for k in sorted(out)]

    def _consider(self, lm: LocalMap, pose: Pose, rng: np.random.Generator) -> None:
        """Cache point assignment (section 2.6.1) and separation (2.6.2)."""
        m, p = self.mem, self.params
        if m.informed:
            return
        for cand in self._candidates(lm):
            k = cand.colour_index
            s = float(cand.size)
            if p.selection == "relative":
                accept = s > m.sizes[k]
            elif p.selection == "prob_absolute":
                accept = bool(rng.random() < absolute_cache_probability(s, k=p.k_absolute))
            else:
                accept = bool(
                    rng.random() < relative_cache_probability(s, m.sizes[k], k=p.k_relative)
                )
            if not accept:
                continue
            centre = to_world(pose, cand.centroid_m)
            near = [
                j
                for j, cp in enumerate(m.caches_m)
                if j != k
                and cp is not None
                and math.hypot(cp[0] - centre[0], cp[1] - centre[1]) < p.separation_m
            ]
            if p.separation == "accept_isolated" and near:
                continue
            if p.separation == "accept_larger" and any(s <= m.sizes[j] for j in near):
                continue
            if p.separation in ("nullify_old", "accept_larger"):
                for j in near:
                    m.caches_m[j] = None
                    m.sizes[j] = 0.0
            m.caches_m[k] = centre
            m.sizes[k] = s

    # ------------------------------------------------------ transitions (step 6)
    def forced_state(self, v: CacheConsView) -> CacheConsState | None:
        """Carrying a colour that has no cache: SPIT_OUT, whatever the state.

        Checked every step, so SPIT_OUT's timer restarts while it holds.
        """
        if v.carried is not None and self.mem.caches_m[v.carried] is None:
            return CacheConsState.SPIT_OUT
        return None

    def handlers(self) -> Mapping[enum.Enum, Handler[CacheConsView]]:
        S = CacheConsState
        return {
            S.PU_SCAN: Handler(self._leave_pu_scan, self._wander),
            S.PU_TARGET: Handler(self._leave_pu_target, self._approach),
            S.HOMING: Handler(self._leave_homing, self._go_home),
            S.DE_PUSH: Handler(self._leave_de_push, always(PUSH)),
            S.DE_BACKUP: Handler(self._leave_de_backup, always(BACKUP)),
            S.EXILE: Handler(self._leave_exile, self._exile),
            S.SPIT_OUT: Handler(self._leave_spit_out, self._spit_out),
        }

    def _leave_pu_scan(self, v: CacheConsView, rng: np.random.Generator) -> CacheConsState:
        if v.lm.carried is not None:
            return CacheConsState.HOMING
        lm, m = v.lm, self.mem
        c = smallest_cluster(filter_clusters(lm, clusters=v.clusters_with_cache))
        if c is None or not rng.random() < pick_up_probability(c.size, k1=self.params.k1):
            return CacheConsState.PU_SCAN
        # Refused if the cluster is visibly connected to its cache (bug 8 fixed:
        # the whole cluster is tested, not only the chosen puck).
        if self._in_cache(c, v):
            return CacheConsState.PU_SCAN
        puck = pickup_puck(c, lm.pucks)
        if puck is None:
            return CacheConsState.PU_SCAN
        m.target_xy_m = puck.xy_m
        m.target_colour = c.colour_index
        return CacheConsState.PU_TARGET

    def _leave_pu_target(self, v: CacheConsView, rng: np.random.Generator) -> CacheConsState:
        if v.lm.carried is not None:
            return CacheConsState.HOMING
        m = self.mem
        now = track_puck(v.lm, m.target_xy_m) if m.target_xy_m is not None else None
        k = m.target_colour
        if now is None or k is None or m.caches_m[k] is None:
            lost = True
        else:
            lost = self._target_in_cache(v, now)
        if lost or m.timer > self.params.pu_target_steps:
            return CacheConsState.PU_SCAN
        m.target_xy_m = now
        return CacheConsState.PU_TARGET

    def _leave_homing(self, v: CacheConsView, rng: np.random.Generator) -> CacheConsState:
        k = v.carried
        if v.lm.carried is None or k is None or self.mem.caches_m[k] is None:
            return CacheConsState.PU_SCAN
        if self._home_reached(v, k):
            return CacheConsState.DE_PUSH
        return CacheConsState.HOMING

    def _leave_de_push(self, v: CacheConsView, rng: np.random.Generator) -> CacheConsState:
        if self._cache_cleared():
            return CacheConsState.PU_SCAN
        if self.mem.timer >= self.params.push_steps:
            return CacheConsState.DE_BACKUP
        return CacheConsState.DE_PUSH

    def _leave_de_backup(self, v: CacheConsView, rng: np.random.Generator) -> CacheConsState:
        if self._cache_cleared():
            return CacheConsState.PU_SCAN
        if self.mem.timer >= self.params.backup_steps:
            return CacheConsState.EXILE
        return CacheConsState.DE_BACKUP

    def _leave_exile(self, v: CacheConsView, rng: np.random.Generator) -> CacheConsState:
        if self._cache_cleared() or self.mem.timer >= self.params.exile_steps:
            return CacheConsState.PU_SCAN
        return CacheConsState.EXILE

    def _leave_spit_out(self, v: CacheConsView, rng: np.random.Generator) -> CacheConsState:
        if self.mem.timer >= self.params.spit_out_steps:
            return CacheConsState.PU_SCAN
        return CacheConsState.SPIT_OUT

    def _in_cache(self, c: Cluster, v: CacheConsView) -> bool:
        """True when any puck of ``c`` lies within the threshold of its colour's cache point."""
        cp = self.mem.caches_m[c.colour_index]
        if cp is None:
            return False
        return self._any_near(v, c.members, cp)

    def _any_near(
        self, v: CacheConsView, members: tuple[int, ...] | list[int], point_m: tuple[float, float]
    ) -> bool:
        """True when any of the pucks ``members`` lies within the threshold of a world point."""
        q = to_robot(v.pose, point_m)
        r2 = self.params.cache_threshold_m**2
        pucks = v.lm.pucks
        return any(
            (pucks[i].xy_m[0] - q[0]) ** 2 + (pucks[i].xy_m[1] - q[1]) ** 2 < r2 for i in members
        )

    def _target_in_cache(self, v: CacheConsView, xy: tuple[float, float]) -> bool:
        """True when the cluster of the puck at ``xy`` touches its colour's cache."""
        lm = v.lm
        for c in lm.clusters:
            if any(lm.pucks[i].xy_m == xy for i in c.members):
                return self._in_cache(c, v)
        return False

    def _home_reached(self, v: CacheConsView, k: int) -> bool:
        """Any puck of the raw carried cluster within the threshold of the cache point."""
        lm = v.lm
        c = lm.carried_cluster
        if c is None:
            gp = lm.gripper_puck
            if gp is None:
                return False
            members = [lm.pucks.index(gp)]
        else:
            members = list(c.members)
        cp = self.mem.caches_m[k]
        if cp is None:
            return False
        return self._any_near(v, members, cp)

    def _cache_cleared(self) -> bool:
        """True when the cache of the colour last taken home has been cleared."""
        k = self.mem.home_colour
        return k is not None and self.mem.caches_m[k] is None

    # ------------------------------------------------------ motion (step 7)
    def _wander(self, v: CacheConsView, rng: np.random.Generator) -> Command:
        return wander(self.vfh, v.lm, rng, sigma_rad=self.params.wander_sigma_rad)

    def _approach(self, v: CacheConsView, rng: np.random.Generator) -> Command:
        if self.mem.target_xy_m is None:
            raise RuntimeError("internal: PU_TARGET without a target")
        return approach_command(self.mem.target_xy_m)

    def _go_home(self, v: CacheConsView, rng: np.random.Generator) -> Command:
        """VFH+ towards the carried colour's cache, not avoiding that colour's pucks."""
        self.mem.home_colour = v.carried
        bearing = self._bearing_to_cache(v, v.carried)
        if bearing is None:
            return self._wander(v, rng)
        return steer_towards(self.vfh, v.lm, bearing, ignore_colour_index=v.carried)

    def _exile(self, v: CacheConsView, rng: np.random.Generator) -> Command:
        """VFH+ away from the cache the robot just deposited at."""
        bearing = self._bearing_to_cache(v, self.mem.home_colour)
        if bearing is None:
            return self._wander(v, rng)
        return steer_towards(self.vfh, v.lm, wrap_angle(bearing + math.pi))

    def _spit_out(self, v: CacheConsView, rng: np.random.Generator) -> Command:
        return spit_out_command(rng, sigma_rad=self.params.wander_sigma_rad)

    def _bearing_to_cache(self, v: CacheConsView, k: int | None) -> float | None:
        """Bearing of colour ``k``'s cache point in the robot frame, or None if it has none."""
        cp = self.mem.caches_m[k] if k is not None else None
        if cp is None:
            return None
        q = to_robot(v.pose, cp)
        return math.atan2(q[1], q[0])
