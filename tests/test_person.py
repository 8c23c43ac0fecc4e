"""A real person as the expert, headless: scripted pygame events (keyboard) and a fake
joystick drive the session window under SDL_VIDEODRIVER=dummy.

A script maps a collection's global step k to what the person does at step k (pygame
events to post, or changes to the fake joystick's state); each happens just before the
session reads its events at the end of step k-1, so the person's input is read at step k.
"""

from __future__ import annotations

import os

os.environ["SDL_VIDEODRIVER"] = "dummy"  # before pygame opens a display

import dataclasses
import logging
import re
from collections.abc import Callable

import numpy as np
import pygame
import pytest

from hgd.algorithms import CoinFlipGate, ConstantSchedule, Records, derive_seed
from conftest import stub_seed_data
from hgd.algorithms.gates import PersonGate
from hgd.algorithms.methods import Need
from hgd.algorithms.robot import RobotGateConfig
from hgd.errors import ConfigError
from hgd.person.config import JoystickConfig, KeyboardConfig, SessionConfig
from hgd.person.devices import JoystickInput, KeyboardInput
from hgd.person.expert import PersonExpert
from hgd.person.window import (
    BANNER_MARGIN,
    NOVICE,
    PERSON,
    TEXT,
    WARN,
    Session,
    wrap_text,
)
from hgd.protocol import ExpertSetup, MethodSetup, make_expert
from hgd.protocol.person import collect_with_person
from hgd.world.config import WorldConfig

WORLD = WorldConfig(road_length=300, time_limit=6.0)  # every rollout ends after 60 steps
FAST = SessionConfig(realtime=False, wait_for_start=False)
KEYBOARD = ExpertSetup(kind="keyboard")
JOYSTICK = ExpertSetup(kind="joystick")


class DoubtfulNovice:
    """Drives straight at 4.5 m/s; its doubt rises by 0.01 each call, so every row's doubt is its own."""

    def __init__(self) -> None:
        self.calls = 0

    def act_and_doubt(self, obs: np.ndarray) -> tuple[np.ndarray, float]:
        self.calls += 1
        return np.array([0.0, 4.5]), 0.01 * self.calls


class FakeJoystick:
    """What JoystickInput reads of a pygame Joystick."""

    def __init__(self) -> None:
        self.axes = [0.0, 1.0, 1.0]  # wheel centred, pedals released
        self.buttons = [False] * 4
        self.attached = True

    def get_axis(self, i: int) -> float:
        return self.axes[i]

    def get_button(self, i: int) -> bool:
        return self.buttons[i]

    def get_init(self) -> bool:
        return self.attached

    def get_instance_id(self) -> int:
        return 7

    def get_name(self) -> str:
        return "fake wheel"

    def get_numaxes(self) -> int:
        return len(self.axes)

    def get_numbuttons(self) -> int:
        return len(self.buttons)


KEYS = {"left": pygame.K_LEFT, "up": pygame.K_UP, "t": pygame.K_t, "space": pygame.K_SPACE,
        "return": pygame.K_RETURN, "escape": pygame.K_ESCAPE, "right": pygame.K_RIGHT}


def key(kind: int, name: str) -> pygame.event.Event:
    return pygame.event.Event(kind, key=KEYS[name], mod=0, unicode="", scancode=0)


def press(name: str) -> list[pygame.event.Event]:
    return [key(pygame.KEYDOWN, name), key(pygame.KEYUP, name)]


Action = pygame.event.Event | Callable[[], None]


@pytest.fixture
def script(monkeypatch):
    """script(actions, answer_prompts=False) -> frames: what the person does at each global step,
    and per step the session's view (step, border colour, message). answer_prompts: the person
    presses return at each prompt and at the closing panel."""
    frames: list[dict] = []

    def install(actions: dict[int, list[Action]], answer_prompts: bool = False) -> list[dict]:
        original = Session.on_step

        def on_step(self: Session, step) -> None:
            if answer_prompts and step.t == 0:
                pygame.event.post(key(pygame.KEYDOWN, "return"))
            for action in actions.get(step.steps + 1, ()):
                action() if callable(action) else pygame.event.post(action)
            try:
                original(self, step)
            finally:
                frames.append({"step": step, "border": tuple(self.screen.get_at((2, 2)))[:3],
                               "message": self.message, "speed": step.env.state.speed})

        monkeypatch.setattr(Session, "on_step", on_step)
        if answer_prompts:  # ... and the closing panel, which waits for a key
            finish = Session.finish
            monkeypatch.setattr(Session, "finish", lambda self: (pygame.event.post(key(pygame.KEYDOWN, "return")),
                                                                 finish(self))[1])
        return frames

    return install


def person_rows(records: Records) -> np.ndarray:
    return np.flatnonzero(records.labelled)


def stage_context(overrides: list[str], root):
    """A pipeline stage's context for the first training seed of the composed config, under root."""
    from pipeline.base import config as C
    from pipeline.runner import StageContext, seed_config
    from pipeline.base.layout import Layout

    cfg = C.compose(overrides)
    seed = int(cfg.protocol.seeds[0])
    return StageContext(seed_config(cfg, seed), Layout(root).for_seed(seed), show_progress=False)


# -- HG-DAgger: takeover by steering or key, hand back by key -----------------------------
def test_takeover_and_hand_back_label_the_persons_steps_and_log_the_doubt_at_takeover(script):
    frames = script({
        5: [key(pygame.KEYDOWN, "left")], 8: [key(pygame.KEYUP, "left")],  # steer: takeover at 5
        15: press("space"),  # hand back at 15
        25: press("t"),  # the takeover key at 25
        30: press("space"),  # hand back at 30
    })
    novice = DoubtfulNovice()
    outcome = collect_with_person(WORLD, KEYBOARD, MethodSetup("hgdagger"), novice, 1, labels=10**6, max_steps=40,
                                  seed=3, session=FAST)
    r = outcome.records
    assert (outcome.reason, outcome.rollouts, len(r)) == ("done", 1, 40)
    assert list(np.flatnonzero(r.takeover)) == [5, 25]
    assert list(person_rows(r)) == [*range(5, 15), *range(25, 30)]
    assert np.array_equal(r.expert_in_control, r.labelled)
    # I: the novice's doubt at the takeover steps (its k-th call is step k-1)
    assert r.interventions() == pytest.approx([0.06, 0.26])
    # labelled rows carry the person's command, executed; the novice's elsewhere
    assert r.expert_action[5] == pytest.approx([0.25 * 0.4, 4.5])  # one step of the left key: 0.25 of full lock
    assert np.allclose(r.executed_action[r.labelled], r.expert_action[r.labelled])
    assert np.allclose(r.executed_action[~r.labelled], r.novice_action[~r.labelled])
    # the window shows who drives
    assert frames[2]["border"] == NOVICE and frames[6]["border"] == PERSON and frames[16]["border"] == NOVICE
    # the very format of the simulated expert's data
    assert len(Records.from_bytes(r.to_bytes())) == 40


def test_handing_back_with_the_wheel_still_turned_does_not_retake_control(script):
    stick = FakeJoystick()

    def wheel(value: float) -> Callable[[], None]:
        return lambda: stick.axes.__setitem__(0, value)

    def button(held: bool) -> Callable[[], None]:
        return lambda: stick.buttons.__setitem__(0, held)

    script({3: [wheel(-0.5)], 6: [button(True)], 7: [button(False)], 9: [wheel(0.0)], 12: [wheel(0.3)], 14: [wheel(0.0)]})
    device = JoystickInput(JoystickConfig(), stick)
    r = collect_with_person(WORLD, JOYSTICK, MethodSetup("hgdagger"), DoubtfulNovice(), 1, labels=10**6, max_steps=20,
                            seed=3, session=FAST, device=device).records
    assert list(np.flatnonzero(r.takeover)) == [3, 12]
    assert list(person_rows(r)) == [3, 4, 5, *range(12, 20)]
    # the axis reads right as +: turned to -0.5 is half lock to the left (invert_steering)
    assert r.expert_action[3, 0] == pytest.approx(0.5 * 0.4) and r.expert_action[12, 0] == pytest.approx(-0.3 * 0.4)


# -- BC and DAgger modes ---------------------------------------------------------------------
def test_bc_mode_labels_every_step_the_person_drives(script):
    script({4: [key(pygame.KEYDOWN, "up")], 9: [key(pygame.KEYUP, "up")]})
    outcome = collect_with_person(WORLD, KEYBOARD, MethodSetup("bc"), None, 0, labels=70, max_steps=10**6, seed=5,
                                  session=FAST)
    r = outcome.records
    assert (len(r), r.n_labels, outcome.rollouts) == (70, 70, 2)  # a 60-step rollout and 10 steps of the next
    assert r.labelled.all() and r.expert_in_control.all() and not r.takeover.any()
    assert np.isnan(r.doubt).all() and np.isnan(r.novice_action).all() and (r.epoch == 0).all()
    assert np.allclose(r.executed_action, r.expert_action)
    assert r.expert_action[4:9, 1] == pytest.approx(4.5 + 0.2 * np.arange(1, 6))  # the up key: +2 m/s per s
    assert r.expert_action[60, 1] == pytest.approx(4.5)  # each rollout starts at the cruise speed


def test_dagger_mode_labels_every_step_and_the_coin_decides_what_is_executed(script):
    script({})
    seed, epoch = 6, 2
    outcome = collect_with_person(WORLD, KEYBOARD, MethodSetup("dagger", ConstantSchedule(0.5)), DoubtfulNovice(),
                                  epoch, labels=80, max_steps=10**6, seed=seed, session=FAST)
    r = outcome.records
    assert r.labelled.all() and len(r) == 80
    assert (r.takeover <= r.expert_in_control).all()  # a coin's takeover gives the person the car
    coin = []
    for rollout, n in ((0, 60), (1, 20)):
        gate = CoinFlipGate(0.5)
        gate.reset(derive_seed(seed, epoch, rollout, 2))
        coin += [gate.decide(None, None).expert_in_control for _ in range(n)]  # type: ignore[arg-type]
    assert list(r.expert_in_control) == coin and 0 < sum(coin) < 80
    mask = r.expert_in_control
    assert np.allclose(r.executed_action[mask], r.expert_action[mask])
    assert np.allclose(r.executed_action[~mask], r.novice_action[~mask])


def test_a_robot_gated_method_hands_the_person_the_car_where_its_gate_says(script):
    """EnsembleDAgger with a person: its registry gate, built from the inputs its needs name (N_1 and D_BC:
    here stubs, the thresholds given), gives the person the car from the step the novice's doubt
    (0.01 a call) exceeds tau_d = 0.155, and the window says who drives."""
    frames = script({})
    seed_data, first = stub_seed_data()
    robot = RobotGateConfig(tau_doubt=0.155, tau_discrepancy=10.0)
    outcome = collect_with_person(WORLD, KEYBOARD, MethodSetup("ensembledagger", robot=robot), DoubtfulNovice(), 1,
                                  labels=10**6, max_steps=30, seed=3, session=FAST,
                                  inputs={Need.FIRST_NOVICE: first, Need.SEED_DATA: seed_data})
    r = outcome.records
    assert len(r) == 30 and list(np.flatnonzero(r.takeover)) == [15]  # the doubt at step k is 0.01 (k + 1)
    assert list(np.flatnonzero(r.expert_in_control)) == list(range(15, 30))
    assert r.labelled[r.expert_in_control].all()  # the person's steps are labelled
    assert frames[10]["border"] == NOVICE and frames[20]["border"] == PERSON
    with pytest.raises(ConfigError, match="robot-gated: its gate needs N_1"):
        collect_with_person(WORLD, KEYBOARD, MethodSetup("ensembledagger", robot=robot), DoubtfulNovice(), 1,
                            labels=10, max_steps=10, seed=3, session=FAST)


# -- ending a session: unplugged joystick, Esc -------------------------------------------
def test_an_unplugged_joystick_slows_the_car_to_a_stop_and_keeps_every_completed_rollout(script, tmp_path, caplog):
    stick = FakeJoystick()
    removed = pygame.event.Event(pygame.JOYDEVICEREMOVED, instance_id=7)
    frames = script({65: [lambda: stick.axes.__setitem__(0, -0.4)], 70: [removed]})
    kept: list[Records] = []

    def persist(records: Records) -> None:
        from pipeline.base.atomic import write_bytes

        kept.append(records)
        write_bytes(tmp_path / "rollout.npz", Records.concatenate(kept).to_bytes())

    with caplog.at_level(logging.WARNING):
        outcome = collect_with_person(WORLD, JOYSTICK, MethodSetup("hgdagger"), DoubtfulNovice(), 1, labels=10**6,
                                      max_steps=10**6, seed=7, session=FAST, on_rollout_end=persist,
                                      device=JoystickInput(JoystickConfig(), stick))
    assert "unplugged" in outcome.reason and outcome.rollouts == 1
    assert "fake wheel" in caplog.text and "slows to a stop" in caplog.text
    after = [f for f in frames if f["step"].steps >= 70]
    assert all(f["step"].decision.expert_in_control and not f["step"].decision.labelled for f in after)
    speeds = [f["speed"] for f in after]
    assert speeds[-1] <= FAST.stop_speed < 4.0 < speeds[0] and np.all(np.diff(speeds[5:]) <= 1e-9)
    assert "slowing to a stop" in after[-1]["message"]
    # the completed rollout is kept, whole; the one in progress is discarded
    assert len(outcome.records) == 60 and (outcome.records.rollout == 0).all()
    on_disk = Records.from_bytes((tmp_path / "rollout.npz").read_bytes())
    assert np.array_equal(on_disk.state, outcome.records.state)
    assert not list(tmp_path.glob("*.tmp")) and not list(tmp_path.glob(".*.tmp"))


def test_a_joystick_reporting_itself_detached_counts_as_unplugged():
    stick = FakeJoystick()
    device = JoystickInput(JoystickConfig(stop_rate=4.5), stick)
    assert device.read(0.1).speed == pytest.approx(4.5) and device.lost is None
    stick.attached = False
    assert device.read(0.1) == (0.0, pytest.approx(4.05), False, False) and "no longer attached" in device.lost
    assert [round(device.read(0.1).speed, 2) for _ in range(10)][-1] == 0.0


def test_esc_in_the_rollout_stage_keeps_the_completed_rollouts_on_disk(script, tmp_path):
    from pipeline import rollout

    # wait_for_start stays on: the script answers the prompts
    ctx = stage_context(["expert=keyboard", "method=bc", "protocol=smoke", "env.time_limit=3",
                         "expert.session.realtime=false"], tmp_path)
    frames = script({75: [key(pygame.KEYDOWN, "escape")]}, answer_prompts=True)
    metrics = rollout.run(ctx, "bc", 1)
    r = Records.from_bytes(ctx.layout.rollout("bc", 1).read_bytes())
    assert metrics["session_end"] == "quit" and metrics["expert_kind"] == "keyboard"
    assert (len(r), r.n_labels, metrics["rollouts"]) == (60, 60, 2)  # rollouts 0 and 1 of 30 steps; 2 discarded
    assert frames[-1]["step"].steps == 74
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]


def test_a_crash_mid_session_keeps_the_completed_rollouts_on_disk(script, tmp_path, monkeypatch):
    import hgd.protocol.person
    from pipeline import rollout

    class Crashing(KeyboardInput):
        reads = 0

        def read(self, dt):
            Crashing.reads += 1
            if Crashing.reads == 50:
                raise RuntimeError("the person's code broke")
            return super().read(dt)

    monkeypatch.setattr(hgd.protocol.person, "make_input", lambda config: Crashing(config))
    script({})
    ctx = stage_context(["expert=keyboard", "method=bc", "protocol=smoke", "env.time_limit=2",
                         "expert.session.realtime=false", "expert.session.wait_for_start=false"], tmp_path)
    with pytest.raises(RuntimeError, match="broke"):
        rollout.run(ctx, "bc", 1)
    r = Records.from_bytes(ctx.layout.rollout("bc", 1).read_bytes())
    assert len(r) == 40 and list(np.unique(r.rollout)) == [0, 1]  # rollouts of 20 steps; the 3rd was under way
    assert not [p for p in tmp_path.rglob("*") if p.name.endswith(".tmp")]


# -- what the window says between rollouts, and tau on the doubt bar ------------------------
def _x_in(text: str) -> float:
    return float(re.search(r"x = (-?[0-9.]+) m", text).group(1))


def test_the_panel_after_a_rollout_names_a_collision_and_a_departure_and_waits(monkeypatch):
    """Rollout 1: the person drives straight into the first car in their lane; rollout 2: they
    steer left for 3 steps and leave the road; at the prompt of rollout 3 they press Esc."""
    world = WorldConfig(road_length=300, time_limit=20.0, terminate_on_collision=True, terminate_on_departure=True)
    panels: list[list[str]] = []
    on_step, draw = Session.on_step, Session.draw

    def steer(self: Session, step) -> None:
        if step.rollout == 1 and step.t in (1, 4):
            pygame.event.post(key(pygame.KEYDOWN if step.t == 1 else pygame.KEYUP, "left"))
        on_step(self, step)

    def shown(self: Session, step, banner=None) -> None:  # the person reads the panel, then presses a key
        draw(self, step, banner)
        if banner:
            panels.append(list(banner))
            pygame.event.post(key(pygame.KEYDOWN, "return" if step.rollout < 2 and "close" not in banner[-1] else "escape"))

    monkeypatch.setattr(Session, "on_step", steer)
    monkeypatch.setattr(Session, "draw", shown)
    outcome = collect_with_person(world, KEYBOARD, MethodSetup("bc"), None, 0, labels=10**6, max_steps=10**6, seed=1,
                                  session=SessionConfig(realtime=False))
    assert (outcome.reason, outcome.rollouts) == ("quit", 2)
    collision, departure = outcome.endings
    first, second = (outcome.records.select(outcome.records.rollout == k) for k in (0, 1))
    # the collision: where the ego's front meets the rear of the first car in its lane
    from hgd.evaluation.driving import road

    x0, y0 = first.state[0, :2]
    ahead = min(ob.x for ob in road(world, int(first.seed[0])).obstacles
                if ob.x > x0 and world.lane_center(ob.lane) == pytest.approx(y0))
    assert collision.startswith("collision at x = ")
    assert abs(_x_in(collision) - (ahead - (world.obstacle_length + world.ego_length) / 2)) <= 1.0
    # the departure: the rollout's last step crossed the road edge
    assert departure.startswith("left the road at x = ") and abs(second.state[-1, 1]) <= world.half_width
    assert abs(_x_in(departure) - second.state[-1, 0]) <= 1.0 and second.departure_start[-1]
    # each prompt shows how the previous rollout ended; the closing panel waits for a key
    assert panels[0] == ["Rollout 1: press return to start, Esc to finish"]
    assert panels[1] == [f"Rollout 1 ended: {collision}", "Rollout 2: press return to start, Esc to finish"]
    assert panels[2] == [f"Rollout 2 ended: {departure}", "Rollout 3: press return to start, Esc to finish"]
    assert panels[3] == [f"You quit; rollout 3 was not started: 2 completed rollouts, {outcome.records.n_labels} "
                         "labels kept", "Press any key to close the window"]


def test_the_end_of_a_rollout_in_words():
    from hgd.person.window import describe_end

    world = WorldConfig(road_length=300, time_limit=6.0)
    rows = 5
    records = Records(**{**{k: np.zeros(rows) for k in ("doubt", "distance", "epoch", "rollout", "seed")},
                         "obs": np.zeros((rows, 7)), "state": np.array([[10.0 * i, 0, 0, 4.5] for i in range(rows)]),
                         **{k: np.full((rows, 2), np.nan) for k in ("expert_action", "novice_action", "executed_action")},
                         **{k: np.zeros(rows, bool) for k in ("expert_in_control", "labelled", "takeover", "off_road")},
                         "collision_start": np.array([0, 1, 0, 1, 0], bool),
                         "departure_start": np.array([0, 0, 1, 0, 0], bool)})
    assert describe_end(records, "time limit", 44.6, world) == \
        "time limit (6 s) at x = 45 m (2 collisions at x = 10, 30 m; 1 road departure at x = 20 m before)"
    assert describe_end(records, "collision", 31.0, world) == \
        "collision at x = 31 m (1 collision at x = 10 m; 1 road departure at x = 20 m before)"
    assert describe_end(records, "off road", 60.0, world) == "left the road at x = 20 m (2 collisions at x = 10, 30 m before)"
    assert describe_end(records, "end of road", 296.0, world).startswith("finished: reached the end of the road")
    assert describe_end(records, None, 41.0, world, "all 5 labels collected").startswith("all 5 labels collected at x = 41 m")


def test_tau_comes_from_the_threshold_file_and_is_drawn_on_the_doubt_bar(tmp_path, monkeypatch):
    from pipeline.base.atomic import write_json
    from pipeline.person import person_session

    common = ["expert=keyboard", "protocol=smoke"]
    elsewhere = tmp_path / "no_pipeline"  # no DVC pipeline's threshold file to fall back on
    ctx = stage_context(common, tmp_path)
    assert person_session(ctx, elsewhere).threshold is None  # no file: no tau
    write_json(ctx.layout.threshold(), {"tau": 0.1, "interventions": 4, "used": 1, "note": "", "log": [0.1]})
    session = person_session(ctx, elsewhere)
    assert session.threshold == 0.1 and session.show_threshold
    assert person_session(stage_context([*common, "expert.session.threshold=0.02"], tmp_path), elsewhere).threshold == 0.02
    hidden = person_session(stage_context([*common, "expert.session.show_threshold=false"], tmp_path), elsewhere)
    assert hidden.threshold is None and not hidden.show_threshold
    # the pipeline's file when the session's root has none; a seed without tau marks none
    other = stage_context(common, tmp_path / "person")
    assert person_session(other, tmp_path).threshold == 0.1
    write_json(ctx.layout.threshold(), {"tau": None, "interventions": 0, "used": 0, "log": [],
                                        "note": "HG-DAgger's gate never fired in 2 epochs: no tau"})
    assert person_session(ctx, elsewhere).threshold is None

    # on the bar (log scale over doubt_range 1e-6..1): tau = 0.1 at 5/6 of its 200 px, from x = 400
    pixels = []
    draw = Session.draw

    def drawn(self: Session, step, banner=None) -> None:
        draw(self, step, banner)
        pixels.append(tuple(self.screen.get_at((400 + round(200 * 5 / 6), self.size[1] + 8 + 30)))[:3])

    monkeypatch.setattr(Session, "draw", drawn)
    for config, marked in ((session, True), (hidden, False)):
        pixels.clear()
        config = dataclasses.replace(config, realtime=False, wait_for_start=False, threshold=0.1)
        collect_with_person(WORLD, KEYBOARD, MethodSetup("hgdagger"), DoubtfulNovice(), 1, labels=10**6, max_steps=3,
                            seed=1, session=config)
        assert pixels and all((p == TEXT) is marked for p in pixels)


class TenPxFont:
    """A font whose every character is 10 px wide (what wrap_text measures with)."""

    def size(self, text: str) -> tuple[int, int]:
        return 10 * len(text), 16


def test_wrap_text_breaks_between_words_and_cuts_a_word_too_long_for_a_line():
    font = TenPxFont()
    # 75 px: "aaa bbb" is 70 px and fits, "aaa bbb ccc" (110 px) does not
    assert wrap_text("aaa bbb ccc", font, 75) == ["aaa bbb", "ccc"]
    # a 12-letter word in 50 px lines: 5 + 5 + 2 letters, the next word joins the last piece
    assert wrap_text("abcdefghijkl mn", font, 50) == ["abcde", "fghij", "kl mn"]
    long = "Rollout 3 ended: collision at x = 412 m (2 road departures at x = 58, 81 m before)"
    lines = wrap_text(long, font, 300)
    assert lines == ["Rollout 3 ended: collision at", "x = 412 m (2 road departures", "at x = 58, 81 m before)"]
    assert all(font.size(line)[0] <= 300 for line in lines)  # 290, 280 and 230 px
    assert " ".join(lines) == long and wrap_text("", font, 300) == [""]


def test_a_long_message_is_wrapped_inside_the_window(monkeypatch, tmp_path):
    """A message three windows long: every line it is drawn in fits the window's width, its words
    all shown in order; the banner's box leaves the window's edges clear."""
    long = ("Rollout 12 ended: collision at x = 987 m (3 collisions at x = 40, 80, 120 m; "
            "4 road departures at x = 55, 66, 77, 88 m before) ") * 4 + "x" * 200  # and one word too long for a line
    seen = []
    draw = Session.draw

    def drawn(self: Session, step, banner=None) -> None:
        self.message = long
        draw(self, step, banner)
        width, height = self.size
        font = self.fonts[22]
        lines = wrap_text(long, font, width - 2 * BANNER_MARGIN)
        seen.append(lines)
        assert all(font.size(line)[0] <= width - 2 * BANNER_MARGIN for line in lines)
        assert "".join(" ".join(lines).split()) == "".join(long.split())  # nothing lost, nothing added
        for y in range(height - 24 - 34 * (len(lines) - 1), height - 23, 34):  # each line's row
            assert WARN not in [tuple(self.screen.get_at((x, y)))[:3] for x in (*range(8), *range(width - 8, width))]
            assert tuple(self.screen.get_at((width // 2 - 200, y - 9)))[:3] == WARN  # the box is there
        pygame.image.save(self.screen, str(tmp_path / "long_message.png"))

    monkeypatch.setattr(Session, "draw", drawn)
    collect_with_person(WORLD, KEYBOARD, MethodSetup("bc"), None, 1, labels=10**6, max_steps=2, seed=1, session=FAST)
    assert seen and len(seen[0]) >= 4


def test_a_persons_sessions_are_ignored_by_git_and_dvc():
    import shutil
    import subprocess
    import sys
    from pathlib import Path

    root = Path(__file__).resolve().parent.parent
    if shutil.which("git") is None or not (root / ".git").exists():
        pytest.skip("not a git checkout")
    assert subprocess.run(["git", "check-ignore", "-q", "outputs/person/x"], cwd=root).returncode == 0
    assert subprocess.run(["git", "check-ignore", "-q", "outputs/report/x"], cwd=root).returncode == 1
    dvc = Path(sys.executable).parent / "dvc"
    if dvc.exists():
        assert subprocess.run([str(dvc), "check-ignore", "-q", "outputs/person/x"], cwd=root).returncode == 0


@pytest.mark.slow
def test_collect_command_gathers_a_persons_data_and_trains_on_it(script, tmp_path):
    from pipeline import collect
    from pipeline.base.layout import Layout

    script({10: [key(pygame.KEYDOWN, "left")], 12: [key(pygame.KEYUP, "left")]})
    common = [f"root={tmp_path}", "expert=keyboard", "protocol=smoke", "env.time_limit=3",
              "expert.session.realtime=false", "expert.session.wait_for_start=false", "protocol.seed_labels=60",
              "protocol.labels_per_epoch=20", "protocol.max_steps_per_epoch=90", "novice.members=2",
              "novice.hidden=[8]", "novice.max_epochs=3"]
    seed = collect.main([*common, "epoch=0"], show_progress=False)
    # a session is one run, named by the first of protocol.seeds (the smoke protocol's 1)
    assert seed["seed"]["seed_1"]["labels"] == 60 and seed["train-0"]["seed_1"]["labels"] == 60
    first = collect.main([*common, "epoch=1", "method=hgdagger"], show_progress=False)
    assert first["rollout-hgdagger-1"]["seed_1"]["session_end"] == "done"
    assert first["aggregate-hgdagger-1"]["seed_1"]["labels"] == 60 + first["rollout-hgdagger-1"]["seed_1"]["labels"]
    assert Layout(tmp_path).for_seed(1).novice("hgdagger", 1).exists()
    with pytest.raises(SystemExit):
        collect.main([f"root={tmp_path}", "epoch=1", "method=hgdagger"])  # the simulated expert is not a person


# -- real time ---------------------------------------------------------------------------
def test_a_step_slower_than_the_policy_period_is_reported(script, caplog):
    class SlowOnce(DoubtfulNovice):
        def act_and_doubt(self, obs):
            if self.calls == 5:
                import time

                time.sleep(0.08)
            return super().act_and_doubt(obs)

    script({})
    world = WorldConfig(road_length=300, policy_frequency=20.0, simulation_frequency=20.0)
    with caplog.at_level(logging.WARNING):
        outcome = collect_with_person(world, KEYBOARD, MethodSetup("hgdagger"), SlowOnce(), 1, labels=10**6,
                                      max_steps=10, seed=1, session=SessionConfig(wait_for_start=False))
    assert outcome.late_steps >= 1 and "can't keep up" in caplog.text


# -- configuration -----------------------------------------------------------------------
def test_device_mappings_are_validated_naming_the_field():
    with pytest.raises(ConfigError, match=r"expert\.input\.steer_left: unknown key name 'lfet'"):
        KeyboardConfig(steer_left="lfet")
    with pytest.raises(ConfigError, match=r"expert\.input\.handback and expert\.input\.takeover are the same key"):
        KeyboardConfig(handback="t")
    with pytest.raises(ConfigError, match=r"expert\.input\.dead_band"):
        JoystickConfig(dead_band=1.5)
    with pytest.raises(ConfigError, match=r"expert\.input\.cruise_speed"):
        JoystickConfig(cruise_speed=9.0)
    with pytest.raises(ConfigError, match=r"expert\.input\.steering_axis=5 but 'fake wheel' has 3 axes"):
        JoystickInput(JoystickConfig(steering_axis=5), FakeJoystick())
    with pytest.raises(ConfigError, match=r"expert\.input\.brake_axis and expert\.input\.steering_axis"):
        JoystickConfig(brake_axis=0)
    with pytest.raises(ConfigError, match="unknown expert.kind 'wheel'"):
        ExpertSetup(kind="wheel")
    with pytest.raises(ConfigError, match="real person"):
        make_expert(WORLD, KEYBOARD)


def test_conf_expert_keyboard_and_joystick_compose_into_the_library_configs():
    from pipeline.base import config as C

    for kind, cls in (("keyboard", KeyboardConfig), ("joystick", JoystickConfig)):
        cfg = C.compose([f"expert={kind}"])
        setup = C.expert_setup(cfg)
        assert setup.kind == kind and setup.input == cls() and C.session(cfg) == SessionConfig()
    with pytest.raises(ConfigError, match=r"expert\.input\.dead_band"):
        C.compose(["expert=joystick", "expert.input.dead_band=2"])
    with pytest.raises(ConfigError, match="steering_axes"):
        C.compose(["expert=joystick", "+expert.input.steering_axes=1"])
    assert "input" not in C.compose()["expert"]  # the simulated expert's config is unchanged


def test_keyboard_input_tracks_its_own_events_and_a_tap_shorter_than_a_step_counts():
    device = KeyboardInput()
    expert = PersonExpert(device, 0.1)
    gate = PersonGate(expert)
    for event in press("t"):  # down and up between two reads
        device.handle_event(event)
    expert.act(None, None)  # type: ignore[arg-type]
    assert gate.decide(None, None).takeover  # type: ignore[arg-type]
    device.handle_event(key(pygame.KEYDOWN, "right"))
    device.handle_event(pygame.event.Event(pygame.WINDOWFOCUSLOST))  # no KEYUP will come
    assert expert.act(None, None)[0] == 0.0  # type: ignore[arg-type]
