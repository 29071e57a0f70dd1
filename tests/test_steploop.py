"""The one step loop (tools.steploop): the order of a step, and its observers."""

from __future__ import annotations

from tools.config import DisturbanceConfig
from tools.steploop import Moment, StepLoop, Swarm


class Platform:
    """Records what the swarm asks of it, in order."""

    def __init__(self, n_robots: int = 2) -> None:
        self.n_robots = n_robots
        self.calls: list[tuple] = []
        self.steps = 0

    def observe_all(self) -> list[str]:
        self.calls.append(("observe", self.steps))
        return [f"obs{i}@{self.steps}" for i in range(self.n_robots)]

    def act(self, i: int, command: str) -> None:
        self.calls.append(("act", i, command))

    def step(self) -> None:
        self.steps += 1
        self.calls.append(("step", self.steps))

    def shift_pucks(self, distance_m: float, rng: object) -> None:
        self.calls.append(("shift", self.steps))

    def reinsert_pucks(self, rng: object) -> None:
        self.calls.append(("shuffle", self.steps))


class Behaviour:
    def __init__(self, log: list) -> None:
        self.log = log

    def step(self, obs: str, rng: object) -> str:
        self.log.append(("decide", obs))
        return f"cmd({obs})"

    def report(self) -> str:
        self.log.append(("report",))
        return "report"


def swarm_of(platform: Platform, *, shift_every: int = 0, last_step: int = 4) -> Swarm:
    d = DisturbanceConfig(shift_every=shift_every, shift_distance_m=0.1, shuffle_every=0)
    return Swarm(platform, d, platform if shift_every else None, None, last_step=last_step)


def test_a_step_disturbs_observes_acts_then_steps_and_each_command_goes_out_when_made():
    platform = Platform()
    swarm = swarm_of(platform, shift_every=1)
    behaviours = [Behaviour(platform.calls), Behaviour(platform.calls)]
    StepLoop(swarm, behaviours, [None, None], observers=()).run()
    first_two = [
        ("observe", 0),  # never disturbed at step 0
        ("decide", "obs0@0"),
        ("act", 0, "cmd(obs0@0)"),
        ("decide", "obs1@0"),
        ("act", 1, "cmd(obs1@0)"),
        ("step", 1),
        ("shift", 1),
        ("observe", 1),
    ]
    assert platform.calls[:8] == first_two
    assert platform.calls[-1] == ("step", 4) and swarm.step_count == 4  # the last step: no step
    assert [c for c in platform.calls if c[0] == "shift"] == [("shift", k) for k in (1, 2, 3)]


def test_an_environment_acts_then_observes_and_is_never_disturbed_at_its_last_step():
    platform = Platform(n_robots=1)
    swarm = swarm_of(platform, shift_every=1, last_step=2)
    assert swarm.observe() == ["obs0@0"]
    swarm.act(["a"])
    assert swarm.observe() == ["obs0@1"] and swarm.observations == ["obs0@1"]
    swarm.act(["b"])
    swarm.observe()
    assert [c[0] for c in platform.calls] == ["observe", "act", "step", "shift", "observe"] + [
        "act",
        "step",
        "observe",
    ]
    swarm.reset(None)
    assert swarm.step_count == 0 and swarm.observations == []


class Seen:
    """An observer due every ``every`` steps, noting what it saw."""

    def __init__(self, name: str, every: int, log: list, *, reports: bool) -> None:
        self.name, self.every, self.log, self.reports = name, every, log, reports

    def due(self, step: int) -> bool:
        return step % self.every == 0

    def record(self, moment: Moment) -> None:
        got = moment.reports if self.reports else None
        self.log.append((self.name, moment.step, list(moment.observations), got))


def test_observers_record_in_their_order_when_due_before_the_step_with_reports_made_once():
    platform = Platform(n_robots=1)
    log: list = []
    behaviour = Behaviour(log)
    observers = [Seen("a", 2, log, reports=False), Seen("b", 1, log, reports=True)]
    observers.append(Seen("c", 2, log, reports=True))
    loop = StepLoop(swarm_of(platform, last_step=2), [behaviour], [None], observers)
    loop.run()
    assert log == [
        ("a", 0, [], None),  # nothing observed yet at step 0
        ("report",),
        ("b", 0, [], ["report"]),
        ("c", 0, [], ["report"]),  # the same reports
        ("decide", "obs0@0"),
        ("report",),
        ("b", 1, ["obs0@0"], ["report"]),  # the robots' last observations
        ("decide", "obs0@1"),
        ("a", 2, ["obs0@1"], None),
        ("report",),
        ("b", 2, ["obs0@1"], ["report"]),
        ("c", 2, ["obs0@1"], ["report"]),
    ]
    assert loop.step == 2


def test_the_trial_flushes_after_steps_done_and_ticks_progress_once_per_step(tmp_path, monkeypatch):
    import tools.trial as T
    from tools.config import config_from_dict

    flushed: list[tuple[str, int, int]] = []
    flush = T._Recorder.flush

    def spy(self, summary):
        flushed.append((summary["status"], summary["steps_done"], int(self.metrics[-1][0])))
        flush(self, summary)

    ticks: list[int] = []
    monkeypatch.setattr(T._Recorder, "flush", spy)
    monkeypatch.setattr(T._Progress, "record", lambda self, moment: ticks.append(moment.step))
    cfg = config_from_dict(
        {
            "steps": 30,
            "pucks": {"count": 8, "colours": 2},
            "robots": {"count": 2},
            "outputs": {"every": 10, "snapshots": [], "flush_every_s": 0.001},
        }
    )
    T.run_trial(cfg, tmp_path / "t", progress=True)
    assert ticks == list(range(1, 31))  # one per step done
    running = [f for f in flushed if f[0] == "running"]
    assert running and flushed[-1] == ("complete", 30, 30)
    for _, done, last_row in running:  # steps 0..done recorded, step done + 1 not yet
        assert 0 <= done < 30 and last_row == done - done % 10
