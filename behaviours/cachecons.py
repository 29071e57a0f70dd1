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
from dataclasses import dataclass

import numpy as np

from behaviours.base import BehaviourReport, FSMBehaviour, FSMMemory, register
from behaviours.common import (
    cluster_near_point,
    filter_clusters,
    pickup_puck,
    to_robot,
    to_world,
    track_puck,
    wrap_angle,
)
from behaviours.contract import STOP, Command, Observation
from behaviours.deneubourg import (
    absolute_cache_probability,
    pick_up_probability,
    relative_cache_probability,
)
from behaviours.movement import BACKUP, PUSH, approach_command, spit_out_command
from behaviours.probseek import ScanTargetMixin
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


@dataclass
class CacheMemory(FSMMemory):
    """FSM memory plus the caches."""

    caches_m: list[tuple[float, float] | None] | None = None
    sizes: list[float] | None = None
    informed: bool = False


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


@register("cachecons")
class CacheCons(ScanTargetMixin, FSMBehaviour):
    """The CACHECONS finite-state machine."""

    # CacheConsParams has every field the mixin reads, but is not a ProbSeekParams.
    params: CacheConsParams  # type: ignore[assignment]
    mem: CacheMemory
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
        self.mem = CacheMemory(
            state=CacheConsState.PU_SCAN, caches_m=caches, sizes=sizes, informed=informed
        )
        self.vfh = VFHPlus(VFHParams(turn_gain=p.vfh_turn_gain))

    def report(self) -> BehaviourReport:
        assert self.mem.caches_m is not None and self.mem.sizes is not None
        pts = np.array(
            [c if c is not None else (np.nan, np.nan) for c in self.mem.caches_m], float
        ).reshape(-1, 2)
        sizes = np.array(
            [
                s if c is not None else np.nan
                for c, s in zip(self.mem.caches_m, self.mem.sizes, strict=True)
            ],
            float,
        )
        return BehaviourReport(state=self.mem.state.name, cache_points_m=pts, cache_sizes=sizes)

    # ------------------------------------------------------------------ memory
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

    def _update_memory(self, lm: LocalMap, pose: tuple[float, float, float]) -> None:
        """Equation 5: m_j = max(m_j, size(C_j)) for every colour whose cache cluster is in view."""
        m, p = self.mem, self.params
        assert m.caches_m is not None and m.sizes is not None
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
            best = max(lm.clusters, key=lambda c: (c.size, -abs(c.centroid_m[1])))
            return [best]
        out: dict[int, Cluster] = {}
        for c in lm.clusters:
            b = out.get(c.colour_index)
            if b is None or c.size > b.size:
                out[c.colour_index] = c
        return [out[k] for k in sorted(out)]

    def _consider(
        self, lm: LocalMap, pose: tuple[float, float, float], rng: np.random.Generator
    ) -> None:
        """Cache point assignment (section 2.6.1) and separation (2.6.2)."""
        m, p = self.mem, self.params
        if m.informed:
            return
        assert m.caches_m is not None and m.sizes is not None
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

    def _in_cache(self, c: Cluster, lm: LocalMap, pose: tuple[float, float, float]) -> bool:
        """True when any puck of ``c`` lies within the threshold of its colour's cache point."""
        assert self.mem.caches_m is not None
        cp = self.mem.caches_m[c.colour_index]
        if cp is None:
            return False
        q = to_robot(pose, cp)
        r2 = self.params.cache_threshold_m**2
        return any(
            (lm.pucks[i].xy_m[0] - q[0]) ** 2 + (lm.pucks[i].xy_m[1] - q[1]) ** 2 < r2
            for i in c.members
        )

    # ------------------------------------------------------------------ the FSM
    def step(self, observation: Observation, rng: np.random.Generator) -> Command:
        lm = observation.local_map
        pose = observation.pose_m_rad
        if lm is None or pose is None:
            return STOP  # with no pose the robot stops, as in the original
        m, p = self.mem, self.params
        assert m.caches_m is not None
        S = CacheConsState
        self._forget(observation.step, rng)
        self._update_memory(lm, pose)
        self._consider(lm, pose, rng)
        carried = lm.carried
        k_carried = self.context.colours.index(carried) if carried in self.context.colours else None
        no_cache_for_carried = k_carried is not None and m.caches_m[k_carried] is None

        if no_cache_for_carried:
            # Checked every step, so the timer restarts while the condition holds.
            self._enter(S.SPIT_OUT)
        else:
            s = m.state
            if s is S.PU_SCAN:
                if carried is not None:
                    self._enter(S.HOMING)
                else:
                    self._scan_for_pickup(lm, pose, rng)
            elif s is S.PU_TARGET:
                if carried is not None:
                    self._enter(S.HOMING)
                else:
                    now = track_puck(lm, m.target_xy_m) if m.target_xy_m else None
                    k = m.extra.get("target_colour")
                    if now is None or k is None or m.caches_m[k] is None:
                        lost = True
                    else:
                        lost = self._target_in_cache(lm, pose, now, k)
                    if lost or m.timer > p.pu_target_steps:
                        self._enter(S.PU_SCAN)
                    else:
                        m.target_xy_m = now
            elif s is S.HOMING:
                if carried is None or k_carried is None or m.caches_m[k_carried] is None:
                    self._enter(S.PU_SCAN)
                elif self._home_reached(lm, pose, k_carried):
                    self._enter(S.DE_PUSH)
            elif s is S.DE_PUSH:
                if self._cache_cleared():
                    self._enter(S.PU_SCAN)
                elif m.timer >= p.push_steps:
                    self._enter(S.DE_BACKUP)
            elif s is S.DE_BACKUP:
                if self._cache_cleared():
                    self._enter(S.PU_SCAN)
                elif m.timer >= p.backup_steps:
                    self._enter(S.EXILE)
            elif s is S.EXILE:
                if self._cache_cleared() or m.timer >= p.exile_steps:
                    self._enter(S.PU_SCAN)
            elif s is S.SPIT_OUT and m.timer >= p.spit_out_steps:
                self._enter(S.PU_SCAN)
        if m.state is S.HOMING and carried is not None:
            m.extra["home_colour"] = k_carried
        m.timer += 1
        return self._act(lm, pose, rng, k_carried)

    def _scan_for_pickup(
        self, lm: LocalMap, pose: tuple[float, float, float], rng: np.random.Generator
    ) -> None:
        m, p = self.mem, self.params
        assert m.caches_m is not None
        # Clusters of colours that have no cache are removed (REFERENCE step 5).
        clusters = [c for c in filter_clusters(lm) if m.caches_m[c.colour_index] is not None]
        c = smallest_cluster(clusters)
        if c is None or not rng.random() < pick_up_probability(c.size, k1=p.k1):
            return
        # Refused if the cluster is visibly connected to its cache (bug 8 fixed:
        # the whole cluster is tested, not only the chosen puck).
        if self._in_cache(c, lm, pose):
            return
        puck = pickup_puck(c, lm.pucks)
        if puck is None:
            return
        m.target_xy_m = puck.xy_m
        m.extra["target_colour"] = c.colour_index
        self._enter(CacheConsState.PU_TARGET)

    def _target_in_cache(
        self, lm: LocalMap, pose: tuple[float, float, float], xy: tuple[float, float], k: int
    ) -> bool:
        for c in lm.clusters:
            if any(lm.pucks[i].xy_m == xy for i in c.members):
                return self._in_cache(c, lm, pose)
        return False

    def _home_reached(self, lm: LocalMap, pose: tuple[float, float, float], k: int) -> bool:
        """Any puck of the raw carried cluster within the threshold of the cache point."""
        c = lm.carried_cluster
        if c is None:
            gp = lm.gripper_puck
            if gp is None:
                return False
            members = [lm.pucks.index(gp)]
        else:
            members = list(c.members)
        assert self.mem.caches_m is not None
        cp = self.mem.caches_m[k]
        assert cp is not None
        q = to_robot(pose, cp)
        r2 = self.params.cache_threshold_m**2
        return any(
            (lm.pucks[i].xy_m[0] - q[0]) ** 2 + (lm.pucks[i].xy_m[1] - q[1]) ** 2 < r2
            for i in members
        )

    def _cache_cleared(self) -> bool:
        k = self.mem.extra.get("home_colour")
        assert self.mem.caches_m is not None
        return k is not None and self.mem.caches_m[k] is None

    def _act(
        self,
        lm: LocalMap,
        pose: tuple[float, float, float],
        rng: np.random.Generator,
        k_carried: int | None,
    ) -> Command:
        S = CacheConsState
        m = self.mem
        s = m.state
        if s is S.PU_SCAN:
            return self._wander(lm, rng)
        if s is S.PU_TARGET:
            assert m.target_xy_m is not None
            return approach_command(m.target_xy_m)
        if s in (S.HOMING, S.EXILE):
            k = m.extra.get("home_colour") if s is S.EXILE else k_carried
            assert m.caches_m is not None
            cp = m.caches_m[k] if k is not None else None
            if cp is None:
                return self._wander(lm, rng)
            q = to_robot(pose, cp)
            b = math.atan2(q[1], q[0])
            if s is S.HOMING:
                # The carried colour is not an obstacle on the way home.
                return self._steer_to(lm, b, k)
            return self._steer_to(lm, wrap_angle(b + math.pi), None)
        if s is S.DE_PUSH:
            return PUSH
        if s is S.DE_BACKUP:
            return BACKUP
        return spit_out_command(rng, sigma_rad=self.params.wander_sigma_rad)
