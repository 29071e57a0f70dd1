"""Behaviours: the registry and plugins, conformance, and each FSM on hand-made local maps."""

import ast
import enum
import inspect
import math
import re
import sys
import types
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pytest

from behaviours import (
    BEHAVIOURS,
    BehaviourContext,
    Command,
    FSMBehaviour,
    FSMMemory,
    Handler,
    Observation,
    always,
    check_behaviour,
    get_behaviour,
    make_behaviour,
)
from behaviours.bhd import BHD, BHDState
from behaviours.cachecons import CacheCons, CacheConsParams, CacheConsState, informed_caches
from behaviours.movement import PUSH
from behaviours.probseek import ProbSeek, ProbSeekState
from behaviours.registry import Registry, RegistryError
from behaviours.testing import empty_grid, local_map
from visionmap import LocalMap

ROOT = Path(__file__).resolve().parents[1]
CTX = BehaviourContext(colours=("red", "green"), arena_width_m=1.87)
POSE = (0.0, 0.0, 0.0)


class FakeRNG:
    """Stands in for a numpy Generator: fixed draws, to drive transitions."""

    def __init__(self, u=0.0):
        self.u = u

    def random(self):
        return self.u

    def normal(self, loc=0.0, scale=1.0, size=None):
        return loc

    def integers(self, low, high=None, size=None):
        return low if high is not None else 0


ACCEPT, REJECT = FakeRNG(0.0), FakeRNG(0.999)


def obs(lm, pose=POSE, step=0):
    return Observation(image=None, pose_m_rad=pose, step=step, local_map=lm)


# ---------------------------------------------------------------- registry and plugins


def test_registry_lists_builtins_and_the_plugin():
    names = BEHAVIOURS.names()
    assert {"bhd", "probseek", "cachecons"} <= set(names)
    # The demo plugin is installed in the test environment (see the README's test command).
    assert "demo_spin" in names
    spin = get_behaviour("demo_spin")
    assert spin.__module__ == "cachecons_demo_plugin"


def test_unknown_name_suggests_the_closest():
    with pytest.raises(
        RegistryError, match="unknown behaviour 'cachecon'; did you mean 'cachecons'"
    ):
        get_behaviour("cachecon")


def test_registering_twice_is_an_error():
    r = Registry("thing", "cachecons.test_nothing")
    r.register("a", object)
    with pytest.raises(RegistryError, match="already registered"):
        r.register("a", object)


def test_a_plugin_that_fails_to_import_raises_with_its_name():
    r = Registry("thing", "cachecons.test_nothing")
    r.register("broken", "no_such_module_xyz:Thing")
    with pytest.raises(
        RegistryError, match="thing 'broken' could not be loaded from 'no_such_module_xyz:Thing'"
    ):
        r.get("broken")


@pytest.mark.parametrize("name", BEHAVIOURS.names())
def test_conformance(name):
    check_behaviour(get_behaviour(name))


def test_the_demo_plugin_backs_off_at_a_wall_then_spins_again():
    spin = get_behaviour("demo_spin")(context=CTX)
    assert spin.step(obs(local_map()), REJECT) == Command(0.0, 0.5)
    wall = obs(local_map(grid=empty_grid(wall_x_m=0.2)))
    # The new state acts in the step it is entered, and lasts back_steps (3) steps.
    got = [
        (spin.step(wall if k == 0 else obs(local_map()), REJECT), spin.state_name) for k in range(5)
    ]
    assert got == [(Command(-1.0, 0.0), "BACK")] * 3 + [(Command(0.0, 0.5), "SPIN")] * 2
    assert spin.report().state == "SPIN" and np.isnan(spin.report().cache_points_m).all()
    assert spin.step(Observation(None, None, 0), REJECT) == Command(0.0, 0.0)  # no local map


def private_names_used(source: str) -> set[str]:
    """Private names (``_x``, not dunders) that ``source`` imports from our packages or
    reads as attributes without defining them itself."""
    tree = ast.parse(source)
    defined = {n.name for n in ast.walk(tree) if isinstance(n, ast.FunctionDef | ast.ClassDef)} | {
        t.attr
        for n in ast.walk(tree)
        if isinstance(n, ast.Assign | ast.AnnAssign)
        for t in (n.targets if isinstance(n, ast.Assign) else [n.target])
        if isinstance(t, ast.Attribute)
    }
    used = set()
    for n in ast.walk(tree):
        if isinstance(n, ast.ImportFrom) and (n.module or "").split(".")[0] in (
            "behaviours",
            "visionmap",
        ):
            used |= {p for p in n.module.split(".") if p.startswith("_")}
            used |= {a.name for a in n.names if a.name.startswith("_")}
        elif (
            isinstance(n, ast.Attribute)
            and n.attr.startswith("_")
            and not n.attr.startswith("__")
            and n.attr not in defined
        ):
            used.add(n.attr)
    return used


def test_private_names_used_finds_them():
    assert private_names_used("from behaviours.base import _x\nself._no_caches()") == {
        "_x",
        "_no_caches",
    }
    assert (
        private_names_used("def _f(self):\n    self._g = 1\n    return self._f, self._g") == set()
    )


def test_the_demo_plugin_uses_public_names_only():
    plugin = sys.modules[get_behaviour("demo_spin").__module__]
    assert private_names_used(inspect.getsource(plugin)) == set()


def docs_example(monkeypatch) -> tuple[str, types.ModuleType]:
    """The Python example of docs/behaviours.md, and the module it defines."""
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "behaviours.md").read_text(), re.S)
    assert len(blocks) == 1
    mod = types.ModuleType("docs_behaviours_example")
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    exec(compile(blocks[0], "docs/behaviours.md", "exec"), mod.__dict__)
    return blocks[0], mod


def test_the_documented_example_works_and_uses_public_names_only(monkeypatch):
    source, mod = docs_example(monkeypatch)
    assert private_names_used(source) == set()
    check_behaviour(mod.Nearest)
    b = mod.Nearest(context=CTX)
    wandering = b.step(obs(local_map()), np.random.default_rng(0))
    assert b.state_name == "SEEK" and wandering.forward > 0
    c = b.step(obs(local_map([(0.3, 0.0, 1), (0.2, 0.1, 0)])), REJECT)
    assert b.state_name == "APPROACH"
    assert c == Command(1.0, math.atan2(0.1, 0.2))  # the nearest puck, in the step it is seen
    names = []
    for k in range(8):
        c = b.step(obs(local_map([], carried=0) if k < 2 else local_map()), REJECT)
        names.append(b.state_name)
    assert names == ["BACK"] * 6 + ["SEEK"] * 2 and b.mem.pick_ups == 1


class _Two(enum.Enum):
    A = enum.auto()
    B = enum.auto()


@dataclass(frozen=True)
class _NoParams:
    pass


class _Toggle(FSMBehaviour[LocalMap]):
    """A -> B after 2 steps in A, B -> A at once; forced to B while carrying."""

    Params = _NoParams
    State = _Two

    def reset(self):
        self.mem = FSMMemory(state=_Two.A)

    def prepare(self, observation, rng):
        return observation.local_map

    def handlers(self):
        return {
            _Two.A: Handler(
                lambda lm, rng: _Two.B if self.mem.timer >= 2 else _Two.A, always(PUSH)
            ),
            _Two.B: Handler(lambda lm, rng: _Two.A, lambda lm, rng: Command(0.0, self.mem.timer)),
        }

    def forced_state(self, lm):
        return _Two.B if lm.carried is not None else None


def test_fsm_dispatch_timer_and_forced_state():
    t = _Toggle(context=CTX)
    free, carrying = obs(local_map()), obs(local_map([], carried=0))
    seq = [(t.step(free, REJECT), t.state_name, t.mem.timer) for _ in range(4)]
    # B is entered on the third step and acts in it with its timer restarted (0, then + 1).
    assert [s[1:] for s in seq] == [("A", 1), ("A", 2), ("B", 1), ("A", 1)]
    assert seq[2][0] == Command(0.0, 1.0) and seq[0][0] == PUSH
    # The forced state is entered afresh every step its rule holds: the timer never grows,
    # and B's own exit (to A) is not taken.
    assert [(t.step(carrying, REJECT), t.state_name, t.mem.timer) for _ in range(3)] == [
        (Command(0.0, 1.0), "B", 1)
    ] * 3
    assert t.step(free, REJECT) == PUSH and t.state_name == "A"


def test_fsm_table_must_cover_every_state():
    class Partial(_Toggle):
        def handlers(self):
            return {_Two.A: Handler(lambda lm, rng: _Two.A, always(PUSH))}

    with pytest.raises(TypeError, match=r"Partial.handlers\(\) has no handler for \['B'\]"):
        Partial(context=CTX)


def test_params_from_plain_data_with_clear_errors():
    b = make_behaviour("cachecons", {"separation": "ignore", "exile_steps": 10}, context=CTX)
    assert b.params.separation == "ignore" and b.params.exile_steps == 10
    with pytest.raises(ValueError, match="did you mean 'separation'"):
        make_behaviour("cachecons", {"seperation": "ignore"}, context=CTX)
    with pytest.raises(ValueError, match=r"separation: must be one of \['ignore'"):
        make_behaviour("cachecons", {"separation": "sideways"}, context=CTX)
    with pytest.raises(ValueError, match="k2: must be float"):
        make_behaviour("probseek", {"k2": "eight"}, context=CTX)


# ---------------------------------------------------------------- BHD


def test_bhd_drives_forward_and_is_blind_to_pucks():
    b = BHD(context=CTX)
    c = b.step(obs(local_map([(0.15, 0.0, 0), (0.2, 0.0, 0)])), REJECT)
    assert c == Command(1.0, 0.0) and b.state_name == "FORWARD"


def test_bhd_turns_at_a_wall():
    b = BHD(context=CTX)
    c = b.step(obs(local_map(grid=empty_grid(wall_x_m=0.12))), REJECT)
    assert b.mem.state is BHDState.TURN
    assert c.forward == 0.0 and abs(c.turn_rad) == pytest.approx(math.pi / 2)
    assert b.mem.turn.steps == 5


def test_bhd_push_backup_turn_forward_on_contact():
    b = BHD(context=CTX)
    contact = local_map([(0.1, 0.0, 0)], carried=0)  # the gripper puck touches another
    assert b.step(obs(contact), REJECT) == Command(1.0, 0.0)
    assert b.mem.state is BHDState.PUSH
    states = []
    for _ in range(12):
        states.append((b.step(obs(local_map()), REJECT), b.state_name))
    assert [s for _, s in states[:5]] == ["BACKUP"] * 5
    assert all(c == Command(-1.0, 0.0) for c, _ in states[:5])
    assert [s for _, s in states[5:10]] == ["TURN"] * 5
    assert states[10][1] == "FORWARD"


# ---------------------------------------------------------------- PROBSEEK


def test_probseek_targets_a_small_cluster_and_approaches_it():
    b = ProbSeek(context=CTX)
    c = b.step(obs(local_map([(0.2, 0.1, 0)])), ACCEPT)
    assert b.mem.state is ProbSeekState.PU_TARGET
    assert c.forward == 1.0 and c.turn_rad == pytest.approx(math.atan2(0.1, 0.2))
    # With a rejecting draw it keeps wandering.
    b2 = ProbSeek(context=CTX)
    b2.step(obs(local_map([(0.2, 0.1, 0)])), REJECT)
    assert b2.mem.state is ProbSeekState.PU_SCAN


def test_probseek_target_lost_and_timeout():
    b = ProbSeek(context=CTX)
    b.step(obs(local_map([(0.2, 0.1, 0)])), ACCEPT)
    b.step(obs(local_map([(0.3, -0.2, 0)])), REJECT)  # nothing within 10 cm of the target
    assert b.mem.state is ProbSeekState.PU_SCAN
    b = ProbSeek(context=CTX)
    b.step(obs(local_map([(0.2, 0.1, 0)])), ACCEPT)
    for _ in range(21):
        b.step(obs(local_map([(0.2, 0.1, 0)])), REJECT)
    assert b.mem.state is ProbSeekState.PU_SCAN


def test_probseek_deposit_sequence():
    b = ProbSeek(context=CTX)
    b.step(obs(local_map([(0.2, 0.1, 0)])), ACCEPT)
    b.step(obs(local_map([], carried=0)), REJECT)
    assert b.mem.state is ProbSeekState.DE_SCAN
    cluster = [(0.25, 0.0, 0), (0.3, 0.0, 0), (0.35, 0.0, 0)]
    b.step(obs(local_map(cluster, carried=0)), ACCEPT)
    assert b.mem.state is ProbSeekState.DE_TARGET
    b.step(obs(local_map([(0.11, 0.0, 0)], carried=0)), REJECT)  # contact
    assert b.mem.state is ProbSeekState.DE_PUSH
    seq = [b.step(obs(local_map()), REJECT) and b.state_name for _ in range(12)]
    assert seq[:5] == ["DE_BACKUP"] * 5
    assert seq[5:10] == ["DE_TURN"] * 5
    assert seq[10] == "PU_SCAN"


def test_probseek_deposits_only_at_its_colour():
    b = ProbSeek(context=CTX)
    b.mem.state = ProbSeekState.DE_SCAN
    b.step(obs(local_map([(0.25, 0.0, 1), (0.3, 0.0, 1)], carried=0)), ACCEPT)
    assert b.mem.state is ProbSeekState.DE_SCAN


# ---------------------------------------------------------------- CACHECONS


def cc(**kw):
    return CacheCons(CacheConsParams(**kw), context=CTX)


def test_first_cluster_seen_becomes_the_cache():
    b = cc()
    b.step(
        obs(
            local_map([(0.2, 0.0, 0), (0.27, 0.0, 0), (0.3, 0.2, 1)]), pose=(1.0, 0.5, math.pi / 2)
        ),
        REJECT,
    )
    rep = b.report()
    # The largest cluster in view (the paper's L), in the world frame: pose (+) centroid.
    assert rep.cache_points_m[0] == pytest.approx([1.0, 0.5 + 0.235], abs=1e-9)
    assert rep.cache_sizes[0] == 2
    assert np.isnan(rep.cache_points_m[1]).all()


def test_original_candidate_rule_takes_every_colour():
    b = cc(candidate="largest_per_colour", separation="ignore")
    b.step(obs(local_map([(0.2, 0.0, 0), (0.27, 0.0, 0), (0.3, 0.2, 1)])), REJECT)
    assert np.isfinite(b.report().cache_points_m).all()


def test_memory_follows_equation_5():
    b = cc()
    b.step(obs(local_map([(0.2, 0.0, 0), (0.27, 0.0, 0)])), REJECT)
    assert b.report().cache_sizes[0] == 2
    # The cache cluster seen larger: remembered size grows, the point does not move.
    p0 = b.report().cache_points_m[0].copy()
    b.step(obs(local_map([(0.2, 0.0, 0), (0.27, 0.0, 0), (0.33, 0.0, 0), (0.2, 0.08, 0)])), REJECT)
    assert b.report().cache_sizes[0] == 4
    assert b.report().cache_points_m[0] == pytest.approx(p0)
    # Seen smaller: the memory keeps the maximum.
    b.step(obs(local_map([(0.2, 0.0, 0)])), REJECT)
    assert b.report().cache_sizes[0] == 4


def test_relative_selection_adopts_only_larger_clusters():
    b = cc()
    b.step(obs(local_map([(0.2, 0.0, 0), (0.27, 0.0, 0)])), REJECT)
    far = (3.0, 0.0, 0.0)  # elsewhere in the arena: the old cache is out of view
    b.step(obs(local_map([(0.2, 0.0, 0)]), pose=far), REJECT)
    assert b.report().cache_points_m[0][0] == pytest.approx(0.235)
    b.step(obs(local_map([(0.2, 0.0, 0), (0.27, 0.0, 0), (0.34, 0.0, 0)]), pose=far), REJECT)
    assert b.report().cache_points_m[0][0] == pytest.approx(3.27)
    assert b.report().cache_sizes[0] == 3


def test_prob_relative_never_accepts_smaller_clusters():
    b = cc(selection="prob_relative")
    b.mem.caches_m[0] = (5.0, 5.0)
    b.mem.sizes[0] = 3.0
    b.step(obs(local_map([(0.2, 0.0, 0), (0.27, 0.0, 0)])), ACCEPT)  # d = -1: the original's bug 3
    assert b.report().cache_points_m[0] == pytest.approx([5.0, 5.0])


@pytest.mark.parametrize(
    ("separation", "green_size", "adopted", "red_kept"),
    [
        ("ignore", 1, True, True),
        ("nullify_old", 1, True, False),
        ("accept_isolated", 3, False, True),
        ("accept_larger", 1, False, True),
        ("accept_larger", 3, True, False),
    ],
)
def test_cache_separation(separation, green_size, adopted, red_kept):
    b = cc(separation=separation)
    b.mem.caches_m[0] = (0.45, 0.0)  # a red cache 20 cm from the green candidate
    b.mem.sizes[0] = 2.0
    green = [(0.25 + 0.07 * k, 0.0, 1) for k in range(green_size)]
    b.step(obs(local_map(green), pose=(0.0, 0.0, 0.0)), REJECT)
    rep = b.report()
    assert np.isfinite(rep.cache_points_m[1]).all() == adopted
    assert np.isfinite(rep.cache_points_m[0]).all() == red_kept


def test_pickup_refused_from_the_own_cache_cluster():
    b = cc()
    b.mem.caches_m[0] = (0.25, 0.0)
    b.mem.sizes[0] = 5.0
    b.step(obs(local_map([(0.25, 0.0, 0)])), ACCEPT)  # this puck is in the cache
    assert b.mem.state is CacheConsState.PU_SCAN
    b.step(obs(local_map([(0.25, 0.2, 0)])), ACCEPT)  # a foreign puck of the colour
    assert b.mem.state is CacheConsState.PU_TARGET


def test_cachecons_pickup_target_lost_and_timeout():
    def targeting():
        b = cc()
        b.mem.caches_m[0] = (1.0, 1.0)  # a red cache far away
        b.mem.sizes[0] = 5.0
        b.step(obs(local_map([(0.2, 0.1, 0)])), ACCEPT)
        assert b.mem.state is CacheConsState.PU_TARGET
        return b

    b = targeting()
    b.step(obs(local_map([(0.3, -0.2, 0)])), REJECT)  # nothing within 10 cm of the target
    assert b.mem.state is CacheConsState.PU_SCAN
    b = targeting()
    for _ in range(20):
        b.step(obs(local_map([(0.2, 0.1, 0)])), REJECT)
    assert b.mem.state is CacheConsState.PU_TARGET
    b.step(obs(local_map([(0.2, 0.1, 0)])), REJECT)  # more than 20 steps
    assert b.mem.state is CacheConsState.PU_SCAN


def test_cachecons_homing_ends_when_the_puck_is_lost():
    b = cc()
    b.mem.caches_m[0] = (1.0, 1.0)
    b.mem.sizes[0] = 5.0
    b.step(obs(local_map([], carried=0)), REJECT)
    assert b.mem.state is CacheConsState.HOMING
    b.step(obs(local_map([], carried=0)), REJECT)
    assert b.mem.state is CacheConsState.HOMING  # no timeout
    b.step(obs(local_map([])), REJECT)
    assert b.mem.state is CacheConsState.PU_SCAN


def test_homing_deposit_exile():
    b = cc()
    b.mem.caches_m[0] = (1.0, 1.0)
    b.mem.sizes[0] = 5.0
    c = b.step(obs(local_map([], carried=0), pose=(0.0, 0.0, 0.0)), REJECT)
    assert b.mem.state is CacheConsState.HOMING
    assert c.turn_rad > 0  # the cache lies to the left (45 degrees)
    # Arriving: the carried puck within the threshold of the cache point.
    b.step(obs(local_map([], carried=0), pose=(1.0 - 0.0612, 1.0, 0.0)), REJECT)
    assert b.mem.state is CacheConsState.DE_PUSH
    seq = [
        b.step(obs(local_map(), pose=(0.9, 1.0, 0.0)), REJECT) and b.state_name for _ in range(27)
    ]
    assert seq[:5] == ["DE_BACKUP"] * 5
    assert seq[5:25] == ["EXILE"] * 20
    assert seq[25] == "PU_SCAN"


def test_spit_out_a_colour_without_cache():
    b = cc()  # green cache only; carrying red, and a larger green cluster is L
    b.mem.caches_m[1] = (5.0, 5.0)
    b.mem.sizes[1] = 9.0
    c = b.step(obs(local_map([], carried=0)), REJECT)
    # The carried red puck is the largest cluster in view: it becomes the red cache.
    assert np.isfinite(b.report().cache_points_m[0]).all()
    b2 = cc()
    green = [(0.25, 0.0, 1), (0.32, 0.0, 1)]
    c = b2.step(obs(local_map(green, carried=0)), REJECT)
    assert b2.mem.state is CacheConsState.SPIT_OUT
    assert c.forward == -1.0
    # The rule holds in every state and restarts SPIT_OUT's timer while it holds, so the
    # robot spits for as long as it carries the colour, and 10 steps from the last of them.
    for _ in range(15):
        b2.step(obs(local_map(green, carried=0)), REJECT)
        assert b2.state_name == "SPIT_OUT" and b2.mem.timer == 1
    seq = [b2.step(obs(local_map(green)), REJECT) and b2.state_name for _ in range(10)]
    assert seq == ["SPIT_OUT"] * 9 + ["PU_SCAN"]


def test_no_pose_means_stop():
    b = cc()
    c = b.step(Observation(image=None, pose_m_rad=None, step=0, local_map=local_map()), REJECT)
    assert c == Command(0.0, 0.0)


@pytest.mark.parametrize("n", [1, 2, 4, 8])
def test_informed_caches_on_a_circle(n):
    pts = np.array(informed_caches(n, 1.87, 6 / 8))
    assert np.allclose(np.hypot(*pts.T), 0.5 * 6 / 8 * 1.87)
    if n == 2:
        assert np.allclose(pts, [[0.4959, 0.4959], [-0.4959, -0.4959]], atol=1e-3)
    ctx = BehaviourContext(colours=tuple("abcdefgh"[:n]), arena_width_m=1.87, robot_index=0)
    b = CacheCons(CacheConsParams(n_informed=1), context=ctx)
    assert np.allclose(b.report().cache_points_m, pts)
    b.step(
        obs(local_map([(0.2 + 0.07 * k, 0.0, 0) for k in range(4)], colours=ctx.colours)), ACCEPT
    )
    assert np.allclose(b.report().cache_points_m, pts)  # never reassigned
    uninformed = CacheCons(
        CacheConsParams(n_informed=1), context=BehaviourContext(ctx.colours, robot_index=1)
    )
    assert np.isnan(uninformed.report().cache_points_m).all()


def test_forgetting():
    b = cc(forget_prob=1.0)
    b.mem.caches_m[0] = (1.0, 1.0)
    b.mem.sizes[0] = 3.0
    b.step(obs(local_map()), ACCEPT)
    assert np.isnan(b.report().cache_points_m).all()
    b = cc(forget_period_steps=100)
    b.mem.caches_m[0] = (1.0, 1.0)
    b.step(obs(local_map(), step=99), REJECT)
    assert np.isfinite(b.report().cache_points_m[0]).all()
    b.step(obs(local_map(), step=100), REJECT)
    assert np.isnan(b.report().cache_points_m[0]).all()


def test_reset_restores_construction_state():
    b = cc(n_informed=0)
    before = repr(b.mem)
    b.step(obs(local_map([(0.2, 0.0, 0), (0.27, 0.0, 0)])), ACCEPT)
    assert repr(b.mem) != before
    b.reset()
    assert repr(b.mem) == before
