"""Reliability: every reader validates what it reads, runs always end, impossible states are refused.

Each bad input is refused with an hgd error (ConfigError, DataError, StorageError) whose
message names the field, entry or file at fault; a stage's command line ends with exit
status 2; a refused file operation leaves the earlier artifact as it was.
"""

from __future__ import annotations

import dataclasses
import inspect
import json
import math
import os
import re
import runpy
import sys
import tempfile
from pathlib import Path
from types import SimpleNamespace

import gymnasium as gym
import numpy as np
import pytest
from conftest import eval_config
from omegaconf import OmegaConf

import hgd
from hgd.algorithms.robot import RobotGateConfig
from hgd.algorithms.schedules import (
    ConstantSchedule,
    ExponentialSchedule,
    LinearSchedule,
)
from hgd.errors import ConfigError, DataError, HgdError, StorageError
from hgd.evaluation.config import SECTIONS as EVAL_SECTIONS
from hgd.evaluation.config import EvalConfig, StartSetConfig
from hgd.experts.gate import GateConfig
from hgd.experts.human import HumanConfig
from hgd.experts.scripted import ExpertConfig
from hgd.novice.ensemble import EnsembleConfig
from hgd.person.config import JoystickConfig, KeyboardConfig, SessionConfig
from hgd.protocol import ProtocolConfig
from hgd.validate import annotated_kinds, from_mapping
from hgd.world import Layout, Obstacle, WorldConfig
from hgd.world.sim import WeaveSim
from pipeline.base import atomic
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes, write_json
from pipeline.runner import StageContext, run_seeds
from pipeline.base.layout import Layout as Artifacts
from pipeline.base.readers import MissingArtifact, read_json, read_tau

W = WorldConfig()


# --------------------------------------------------------------------------
# 1. every number of the world has a range; sizes that drive memory or time are bounded
# --------------------------------------------------------------------------

RANGED = [f for f in dataclasses.fields(WorldConfig) if "range" in f.metadata]


def test_every_number_of_the_world_has_a_documented_range():
    numbers = [f.name for f in dataclasses.fields(WorldConfig) if f.type in ("float", "int", float, int)]
    assert numbers and numbers == [f.name for f in RANGED]
    lines = Path(hgd.world.config.__file__).read_text().splitlines()
    for f in RANGED:  # the range is stated in the field's comment (on its line or just above)
        at = next(i for i, line in enumerate(lines) if line.strip().startswith(f"{f.name}:"))
        above = at
        while lines[above - 1].strip().startswith("#"):
            above -= 1
        comments = " ".join(line.partition("#")[2] for line in lines[above:at + 1])
        assert re.search(r"[(\[][^,()\[\]]*,[^,()\[\]]*[)\]]", comments), f.name


@pytest.mark.parametrize("f", RANGED, ids=lambda f: f.name)
def test_a_world_number_outside_its_range_is_refused(f):
    low, high, low_open, _ = f.metadata["range"]
    above = high * 10 if high > 0 else 1.0
    below = low if low_open else low - 1e-3
    for value in (above, below, math.inf, math.nan, True, "3"):
        with pytest.raises(ConfigError, match=rf"env\.{f.name} must"):
            WorldConfig(**{f.name: value})


@pytest.mark.parametrize("road_length", [1e9, 1e300])
def test_a_huge_road_is_refused_at_once_not_built(road_length, monkeypatch):
    from hgd.world.layout import Layout

    def built(*args, **kwargs):
        raise AssertionError("a road was built before the refusal")

    monkeypatch.setattr(Layout, "__init__", built)
    with pytest.raises(ConfigError, match=r"env\.road_length must lie in \(0, 100000\]"):
        C.compose([f"env.road_length={road_length}"])


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        # 100 km of 0.1 m cars 0.2 m apart: a million obstacles per reset
        ({"road_length": 100_000, "obstacle_spacing": 0.2, "obstacle_jitter": 0.0, "obstacle_length": 0.1,
          "ego_length": 0.1, "ego_start_x": 0.0}, "obstacles"),
        ({"policy_frequency": 1.0, "simulation_frequency": 5000.0}, "sub-steps per step"),
        ({"time_limit": 86_400.0, "simulation_frequency": 1000.0}, "sub-steps per episode"),
        ({"terminate_on_collision": 1}, "terminate_on_collision must be true or false"),
    ],
)
def test_costs_of_a_reset_a_step_and_an_episode_are_bounded(kwargs, named):
    with pytest.raises(ConfigError, match=named):
        WorldConfig(**kwargs)


@pytest.mark.parametrize(
    ("overrides", "named"),
    [  # one per config section: a size far above its bound
        (["env.road_length=1e300"], "env.road_length must lie in (0, 100000], got 1e+300"),
        (["eval.safety.samples=1000000"], "eval.safety.samples must lie in [1, 100000], got 1000000"),
        (["novice.members=65"], "novice.members must lie in [2, 64], got 65"),
        (["novice.hidden=[32,5000]"], "novice.hidden[1] must lie in [1, 4096], got 5000"),
        (["protocol.epochs=101"], "protocol.epochs must lie in [1, 100], got 101"),
        (["protocol.max_seed_steps=100000000"], "protocol.max_seed_steps must lie in [1, 10000000], got 100000000"),
        (["expert.gate.ttc=1e9"], "expert.gate.ttc must lie in [0, 3600], got 1000000000.0"),
        (["expert.human.reaction_delay=1e9"], "expert.human.reaction_delay must lie in [0, 60], got 1000000000.0"),
        (["expert.driver.plan_distance=1e9"], "expert.driver.plan_distance must lie in (0, 100000], got 1000000000.0"),
        (["methods.thriftydagger.robot.critic_steps=100000000"],
         "methods.thriftydagger.robot.critic_steps must lie in [0, 1000000], got 100000000"),
        (["methods.thriftydagger.robot.gamma=1.5"], "methods.thriftydagger.robot.gamma must lie in (0, 1], got 1.5"),
        (["methods.ensembledagger.robot.alpha=0"], "methods.ensembledagger.robot.alpha must lie in (0, 1), got 0.0"),
        (["methods.dagger.schedule.decay=2"], "methods.dagger.schedule.decay must lie in [0, 1], got 2.0"),
        (["expert=keyboard", "expert.input.steer_rate=1e9"], "expert.input.steer_rate must lie in (0, 1000], got 1000000000.0"),
        (["expert=joystick", "expert.input.device=5000"], "expert.input.device must lie in [0, 1023], got 5000"),
        (["expert=keyboard", "expert.session.stop_timeout=1e9"],
         "expert.session.stop_timeout must lie in (0, 86400], got 1000000000.0"),
    ],
)
def test_params_refuses_a_size_beyond_its_bound_with_exit_2_and_writes_nothing(monkeypatch, capsys, overrides, named):
    written = []
    monkeypatch.setattr(atomic, "write_text", lambda *a: written.append(a))  # params.yaml is never touched
    monkeypatch.setattr(sys, "argv", ["pipeline.params", *overrides])
    sys.modules.pop("pipeline.params", None)
    with pytest.raises(SystemExit) as exit_:
        runpy.run_module("pipeline.params", run_name="__main__")
    # refused at composition: nothing written (a bound, not a clock, says no work was done)
    assert exit_.value.code == 2 and not written
    assert capsys.readouterr().err == f"error: {named}\n"


# --------------------------------------------------------------------------
# 1b. every number of every other config section has a documented range (hgd.validate)
# --------------------------------------------------------------------------

SECTIONS = [  # (config dataclass, its key path)
    (EvalConfig, "eval"), *((kind, f"eval.{name}") for name, kind in EVAL_SECTIONS.items()),
    (EnsembleConfig, "novice"), (ProtocolConfig, "protocol"), (GateConfig, "expert.gate"),
    (HumanConfig, "expert.human"), (ExpertConfig, "expert.driver"), (RobotGateConfig, "robot"),
    (ExponentialSchedule, "schedule"), (LinearSchedule, "schedule"), (ConstantSchedule, "schedule"),
    (KeyboardConfig, "expert.input"), (JoystickConfig, "expert.input"), (SessionConfig, "expert.session"),
]
RANGE_TEXT = r"([(\[])[^,()\[\]]*,[^()\[\]]*([)\]])"  # "(0, 100]", "[1, 10,000]", "(0, 1)"


@pytest.mark.parametrize(("cls", "section"), SECTIONS, ids=lambda x: x if isinstance(x, str) else x.__name__)
def test_every_number_of_every_section_has_a_documented_range(cls, section):
    kinds = annotated_kinds(cls)
    numbers = [f.name for f in dataclasses.fields(cls) if kinds[f.name] & {int, float} and bool not in kinds[f.name]]
    ranged = [f.name for f in dataclasses.fields(cls) if "range" in f.metadata]
    assert numbers and numbers == ranged
    lines, _ = inspect.getsourcelines(cls)
    for f in dataclasses.fields(cls):
        if f.name not in ranged:
            continue
        at = next(i for i, line in enumerate(lines) if re.match(rf"\s*{f.name}: [^=]+ = ", line))  # not the docstring
        above = at
        while lines[above - 1].strip().startswith("#"):
            above -= 1
        comments = " ".join(line.partition("#")[2] for line in lines[above:at + 1])
        r = f.metadata["range"]
        brackets = {(m.group(1), m.group(2)) for m in re.finditer(RANGE_TEXT, comments)}
        assert ("(" if r.low_open else "[", ")" if r.high_open else "]") in brackets, (f.name, comments)


# what a bound needs of the other settings to make a valid config (their joint checks), and the value
# accepted next to an open end where the nearest float inside would break one
COMPANIONS = {
    ("FinalConfig", "layouts", "high"): {"samples": 10_000},
    ("FinalConfig", "samples", "low"): {"layouts": 1},
    ("ClassificationConfig", "threshold_min", "high"): {"threshold_max": 1_000_000},
    ("ClassificationConfig", "threshold_max", "low"): {"threshold_min": 5e-324},
    ("StartSetConfig", "speed_min", "high"): {"speed_max": 100},
    ("StartSetConfig", "speed_max", "low"): {"speed_min": 5e-324},
    ("GateConfig", "ttc", "high"): {"return_ttc": 3600},
    ("GateConfig", "return_ttc", "low"): {"ttc": 0},
    ("GateConfig", "max_heading", "low"): {"return_heading": 0},
    ("GateConfig", "return_heading", "high"): {"max_heading": math.pi},
    ("KeyboardConfig", "cruise_speed", "high"): {"speed_range": (0.0, 100.0)},
    ("JoystickConfig", "cruise_speed", "high"): {"speed_range": (0.0, 100.0)},
    **{("JoystickConfig", axis, "low"): {"steering_axis": 1} for axis in ("throttle_axis", "brake_axis")},
    **{("JoystickConfig", button, "low"): {"handback_button": 1}
       for button in ("faster_button", "slower_button", "takeover_button")},
    ("JoystickConfig", "pedal_released", "low"): {"pedal_pressed": 1.0},
    ("JoystickConfig", "pedal_pressed", "high"): {"pedal_released": -1.0},
}
INSIDE = {("ClassificationConfig", "threshold_max", "low"): 1e-323}


def _ranged_fields():
    for cls, section in SECTIONS:
        kinds = annotated_kinds(cls)
        for f in dataclasses.fields(cls):
            if "range" in f.metadata:
                integer = int in kinds[f.name] and float not in kinds[f.name]
                yield pytest.param(cls, section, f.name, f.metadata["range"], integer, id=f"{cls.__name__}.{f.name}")


@pytest.mark.parametrize(("cls", "section", "name", "r", "integer"), list(_ranged_fields()))
def test_a_number_beyond_either_end_of_its_range_is_refused_naming_the_key(cls, section, name, r, integer):
    if integer:
        bad = [r.low - 1, r.high + 1, 10**12, 2.5, True, "3"]
    else:
        bad = [r.low if r.low_open else math.nextafter(r.low, -math.inf),
               r.high if r.high_open else math.nextafter(r.high, math.inf), 1e300, -1e300, math.nan, math.inf, True, "3"]
    for value in bad:
        with pytest.raises(ConfigError, match=rf"^{re.escape(section)}\.{name} must (lie in|be an integer|be a finite)"):
            cls(**{name: value})


@pytest.mark.parametrize(("cls", "section", "name", "r", "integer"), list(_ranged_fields()))
def test_a_number_at_either_end_of_its_range_is_accepted(cls, section, name, r, integer):
    for end, bound, is_open, inward in (("low", r.low, r.low_open, math.inf), ("high", r.high, r.high_open, -math.inf)):
        value = INSIDE.get((cls.__name__, name, end), math.nextafter(bound, inward) if is_open else bound)
        config = cls(**{name: value}, **COMPANIONS.get((cls.__name__, name, end), {}))
        assert getattr(config, name) == value


@pytest.mark.parametrize(
    ("make", "named"),
    [
        (lambda: EnsembleConfig(hidden=(32, 4097)), r"^novice\.hidden\[1\] must lie in \[1, 4096\], got 4097$"),
        (lambda: EnsembleConfig(hidden=(0,)), r"^novice\.hidden\[0\] must lie in \[1, 4096\], got 0$"),
        (lambda: EnsembleConfig(hidden=(32.0,)), r"^novice\.hidden\[0\] must be an integer, got 32\.0$"),
        (lambda: EnsembleConfig(hidden=(32,) * 33), r"^novice\.hidden must be a tuple of at most 32 layer widths"),
        (lambda: ProtocolConfig(seeds=tuple(range(1001))),
         r"^protocol\.seeds must list 1 to 1000 training seed values, got 1001$"),
        (lambda: ProtocolConfig(seeds=()), r"^protocol\.seeds must list 1 to 1000 training seed values, got 0$"),
        (lambda: ProtocolConfig(seeds=(1, 2**31)), r"^protocol\.seeds\[1\] must lie in \[0, 2147483647\], got 2147483648$"),
        (lambda: ProtocolConfig(seeds=(1, -1)), r"^protocol\.seeds\[1\] must lie in \[0, 2147483647\], got -1$"),
        (lambda: KeyboardConfig(speed_range=(0.0, 101.0)),
         r"^expert\.input\.speed_range\[1\] must lie in \[0, 100\], got 101\.0$"),
        (lambda: JoystickConfig(speed_range=(-1.0, 8.0)), r"^expert\.input\.speed_range\[0\] must lie in \[0, 100\]"),
    ],
)
def test_the_entries_and_length_of_a_tuple_setting_are_bounded(make, named):
    with pytest.raises(ConfigError, match=named):
        make()


def test_a_tuple_setting_at_its_bounds_is_accepted():
    assert EnsembleConfig(hidden=(4096,) + (1,) * 31).hidden == (4096,) + (1,) * 31
    assert EnsembleConfig(hidden=()).hidden == ()
    seeds = (*range(999), 2**31 - 1)
    assert ProtocolConfig(seeds=seeds).seeds == seeds
    assert KeyboardConfig(speed_range=(0.0, 100.0)).speed_range == (0.0, 100.0)


@pytest.mark.parametrize(
    ("kwargs", "named"),
    [
        # (5 + 1000) / 0.05 = 20,100 x 2 (20 + 1.5) / 0.05 = 860 pixels on the widest road
        ({"map__resolution": 0.05, "map__length": 1000.0}, r"^eval\.map\.resolution 0\.05 m .* up to 17286000 pixels "
                                                           r"per map .* at most 10000000 are allowed$"),
        ({"final__samples": 4}, r"^eval\.final\.samples 4 must be at least eval\.final\.layouts 5"),
    ],
)
def test_joint_sizes_of_the_evaluation_are_bounded(kwargs, named):
    with pytest.raises(ConfigError, match=named):
        eval_config(**kwargs)
    assert eval_config(map__resolution=0.05).map.resolution == 0.05  # 900 x 860 pixels
    assert eval_config(final__samples=5).final.samples == 5


def test_a_bound_in_a_section_is_named_by_its_full_key_through_compose():
    for override, named in (("protocol.seeds=[" + ",".join(map(str, range(1001))) + "]", r"^protocol\.seeds must list"),
                            ("expert.gate.return_heading=4", r"^expert\.gate\.return_heading must lie in \[0, 3\.14159\]"),
                            ("eval.map.curvatures=1001", r"^eval\.map\.curvatures must lie in \[2, 1000\], got 1001$")):
        with pytest.raises(ConfigError, match=named):
            C.compose([override])


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("eval.start_set.y_range=4", "eval.start_set.y_range 4.0 puts the car off the road"),
        ("eval.start_set.y_range=2.5", "eval.start_set.y_range 2.5 puts the car off the road"),
        ("env.road_length=60", "S is empty"),
        ("env.lane_width=1.6 env.ego_width=1.6 env.obstacle_width=1.6 env.obstacle_spacing=10 env.obstacle_jitter=0 "
         "env.obstacle_length=3 env.ego_length=3", "leave no passable gap"),
        ("eval.start_set.speed_max=12", "eval.start_set.speed_max 12.0 exceeds env.max_speed"),
        ("eval.start_set.heading_deg=200", r"eval.start_set.heading_deg must lie in \(0, 180\], got 200.0"),
    ],
)
def test_evaluation_starts_the_world_would_refuse_are_refused_before_any_work(override, named):
    """Among them (issue 23) a world whose S is empty and one whose cars leave no passable gap."""
    with pytest.raises(ConfigError, match=named):
        C.compose(override.split())


# --------------------------------------------------------------------------
# 8. a bool is not a number, in every config section
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("cls", "section", "key"),
    [
        (WorldConfig, "world", "lane_width"),
        (EvalConfig, "eval", "drive_s"),
        (StartSetConfig, "eval.start_set", "stall_speed"),
        (HumanConfig, "expert.human", "reaction_delay"),
        (GateConfig, "expert.gate", "ttc"),
        (EnsembleConfig, "novice", "members"),
        (ProtocolConfig, "protocol", "epochs"),
    ],
)
def test_from_mapping_refuses_a_bool_for_a_number(cls, section, key):
    with pytest.raises(ConfigError, match=rf"^{section}\.{key} must be a number, got True$"):
        from_mapping(cls, {key: True}, section)


def test_the_env_refuses_a_bool_lane_width():
    with pytest.raises(ConfigError, match=r"world\.lane_width must be a number"):
        gym.make(hgd.ENV_ID, world={"lane_width": True})
    with pytest.raises(ConfigError, match=r"env\.lane_width must be a finite number, got True"):
        WorldConfig(lane_width=True)


# --------------------------------------------------------------------------
# 6. reset(options=...) checks every entry and names the offending one
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "named"),
    [
        # the options themselves
        ([("lane", 0)], "reset options must be a mapping"),
        ("lane", "reset options must be a mapping"),
        ({1: 2, "lanes": 0}, r"unknown reset option\(s\): 1, lanes"),
        # obstacles
        ({"obstacles": [1, 2, 3]}, r"obstacles\[0\] must be a pair \(x, lane\), got 1"),
        ({"obstacles": [(40.0,)]}, r"obstacles\[0\] must be a pair"),
        ({"obstacles": [(40.0, 0), (70.0, 1, 2)]}, r"obstacles\[1\] must be a pair"),
        ({"obstacles": "40,0"}, "obstacles must be a list of"),
        ({"obstacles": {"x": 40.0, "lane": 0}}, "obstacles must be a list of"),
        ({"obstacles": 40.0}, "obstacles must be a list of"),
        ({"obstacles": [("40", 0)]}, r"obstacles\[0\]: x must be a finite number"),
        ({"obstacles": [(math.inf, 0)]}, r"obstacles\[0\]: x must be a finite number"),
        ({"obstacles": [(40.0, "left")]}, r"obstacles\[0\]: lane must be 0 \(left\) or 1 \(right\), got 'left'"),
        ({"obstacles": [(40.0, 0), (70.0, 0.5)]}, r"obstacles\[1\]: lane must be 0 .* got 0\.5"),  # not truncated
        ({"obstacles": [(40.0, True)]}, r"obstacles\[0\]: lane must be"),
        ({"obstacles": np.array([[40.0, 1.0], [70.0, 1.5]])}, r"obstacles\[1\]: lane must be"),
        ({"obstacles": np.array([40.0, 1.0])}, r"obstacles\[0\] must be a pair"),
        # lane
        ({"lane": "left"}, r"reset option lane must be 0 \(left\) or 1 \(right\), got 'left'"),
        ({"lane": 0.5}, "reset option lane must be"),
        ({"lane": True}, "reset option lane must be"),
        ({"lane": -1}, "reset option lane must be"),
        ({"lane": 0, "ego": (5.0, 1.5, 0.0, 4.5)}, "ego and lane exclude each other"),
        # ego
        ({"ego": "5.0"}, r"reset option ego must be \(x, y, theta, speed\)"),
        ({"ego": "1234"}, r"reset option ego must be \(x, y, theta, speed\)"),
        ({"ego": 5.0}, r"reset option ego must be \(x, y, theta, speed\)"),
        ({"ego": np.zeros((2, 2))}, r"reset option ego must be \(x, y, theta, speed\)"),
        ({"ego": (5.0, 0.0, 0.0, "fast")}, r"ego\.speed must be a finite number, got 'fast'"),
        ({"ego": (5.0, True, 0.0, 4.0)}, r"ego\.y must be a finite number, got True"),
        ({"ego": {"x": 5.0, "y": 0.0, "theta": None, "speed": 4.0}}, r"ego\.theta must be a finite number"),
        ({"ego": {"x": 5.0, "y": 0.0, "speed": 4.0}}, "ego lacks theta"),
        # the permission
        ({"ego": (5.0, 3.5, 0.0, 4.5), "allow_off_road": "yes"}, "allow_off_road must be true or false"),
        ({"allow_off_road": 1}, "allow_off_road must be true or false"),
    ],
)
def test_bad_reset_options_are_config_errors_naming_the_entry(options, named):
    sim = WeaveSim(W)
    with pytest.raises(ConfigError, match=named):
        sim.reset(seed=0, options=options)


def test_bad_reset_options_through_the_gymnasium_env():
    env = gym.make(hgd.ENV_ID).unwrapped
    for options, named in (([("lane", 0)], "mapping"), ({"obstacles": [(40.0,)]}, r"obstacles\[0\]"),
                           ({"lane": "left"}, "lane")):
        with pytest.raises(ConfigError, match=named):
            env.reset(seed=0, options=options)


def test_a_refused_reset_changes_nothing():
    sim = WeaveSim(W)
    sim.reset(seed=3)
    sim.step([0.1, 5.0])
    before = (sim.state, sim.layout, sim.time, sim.np_random.bit_generator.state)
    for options in ({"obstacles": [(40.0,)]}, {"ego": (5.0, 0.0, 100.0, 4.0)}, {"lane": "left"}):
        with pytest.raises(ConfigError):
            sim.reset(seed=9, options=options)
    assert (sim.state, sim.layout, sim.time, sim.np_random.bit_generator.state) == before


def test_valid_options_in_every_accepted_form_give_the_same_start():
    sim = WeaveSim(W)
    obstacles = [(40.0, 0), (70.0, 1)]
    forms = [
        {"ego": (12.5, -0.7, 0.1, 3.25), "obstacles": obstacles},
        {"ego": np.array([12.5, -0.7, 0.1, 3.25]), "obstacles": np.array(obstacles, dtype=float)},
        {"ego": {"x": 12.5, "y": -0.7, "theta": 0.1, "speed": 3.25}, "obstacles": [Obstacle(40.0, 0), (70.0, 1.0)]},
        {"ego": [12.5, -0.7, 0.1, 3.25], "obstacles": Layout([Obstacle(70.0, 1), Obstacle(40.0, 0)], W),
         "allow_off_road": False},
    ]
    results = [sim.reset(seed=0, options=o) for o in forms]
    for obs, info in results[1:]:
        assert np.array_equal(obs, results[0][0]) and info == results[0][1]
    assert sim.layout.as_array().tolist() == [[40.0, 0.0], [70.0, 1.0]]


# --------------------------------------------------------------------------
# 7. impossible states are refused; unusual ones only when asked for
# --------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("options", "named"),
    [
        ({"ego": (5.0, 0.0, 0.0, W.max_speed + 0.5)}, r"ego\.speed must lie in \[0, env\.max_speed = 10\]"),
        ({"ego": (5.0, 0.0, 0.0, -1.0)}, r"ego\.speed must lie in"),
        ({"ego": (-1.0, 0.0, 0.0, 4.0)}, r"ego\.x must lie on the road"),
        ({"ego": (W.road_length + 1.0, 0.0, 0.0, 4.0)}, r"ego\.x must lie on the road"),
        ({"ego": (5.0, 0.0, 100.0, 4.0)}, r"ego\.theta must be a heading in \[-pi, pi\]"),
        ({"ego": (5.0, 0.0, -3.2, 4.0)}, r"ego\.theta must be a heading"),
        ({"ego": (5.0, 3.5, 0.0, 4.0)}, "starts off the road .* allow_off_road=True"),
        ({"ego": (5.0, -3.01, 0.0, 4.0)}, "starts off the road"),
        ({"ego": (5.0, 8.5, 0.0, 4.0), "allow_off_road": True}, "env.offroad_limit = 5 m beyond the road edge"),
        ({"ego": (5.0, -1e6, 0.0, 4.0), "allow_off_road": True}, "would be gone before it starts"),
        ({"obstacles": [(40.0, 0), (70.0, 1), (42.0, 0)]},
         r"obstacles\[0\] \(x=40\.0\) and obstacles\[2\] \(x=42\.0\) overlap in lane 0"),
        ({"obstacles": [(40.0, 1), (40.0, 1)]}, r"obstacles\[0\] .* and obstacles\[1\] .* overlap in lane 1"),
        ({"obstacles": Layout([Obstacle(40.0, 0), Obstacle(43.0, 0)], W)}, r"obstacles\[0\] .* overlap"),
        ({"obstacles": Layout([], WorldConfig(lane_width=3.5))}, "Layout of another world: its lane_width is 3.5"),
    ],
)
def test_impossible_states_are_refused(options, named):
    with pytest.raises(ConfigError, match=named):
        WeaveSim(W).reset(seed=0, options=options)


def test_unusual_but_possible_states_are_allowed():
    sim = WeaveSim(W)
    _, info = sim.reset(options={"ego": (5.0, 3.5, 0.0, 4.0), "allow_off_road": True})
    assert info["off_road"] and sim.state.y == 3.5
    for ego in ((0.0, 3.0, math.pi, W.max_speed), (W.road_length, -3.0, -math.pi, 0.0)):  # the closed bounds
        sim.reset(options={"ego": ego})
        assert tuple(sim.state) == ego
    # touching cars in one lane, and cars side by side, are a road
    sim.reset(options={"obstacles": [(40.0, 0), (40.0 + W.obstacle_length, 0), (40.0, 1)]})
    assert len(sim.layout) == 3


def test_a_fractional_lane_in_an_obstacle_array_is_refused_not_truncated():
    with pytest.raises(ConfigError, match=r"obstacles\[1\]\.lane must be 0 \(left\) or 1 \(right\), got 0\.7"):
        Layout(np.array([[40.0, 0.0], [70.0, 0.7]]), W)
    assert Layout(np.array([[40.0, 1.0]]), W).obstacles == (Obstacle(40.0, 1),)
    for bad in (Obstacle(40.0, True), Obstacle("40", 0), (40.0, 0)):
        with pytest.raises(ConfigError, match=r"obstacles\[0\]"):
            Layout([bad], W)


# --------------------------------------------------------------------------
# 2. bad files: every reader names the file; a refused write keeps the earlier artifact
# --------------------------------------------------------------------------


def _params_file(tmp_path: Path) -> Path:
    from pipeline.params import write_params

    path = tmp_path / "params.yaml"
    write_params(["protocol=smoke"], path)
    return path


@pytest.mark.parametrize(
    ("content", "named"),
    [
        ("methods: [\n", "is not readable YAML .*while parsing"),
        ("env: {lane_width: 3\n", "is not readable YAML"),
        (b"\xff\xfe\x00params", "is not readable YAML"),
        ("- 1\n- 2\n", "holds a ListConfig, not a mapping"),
        ("", "lacks methods"),
        ("methods: 3\n", "lacks methods"),
        ("methods: {bc: {name: bc}}\n", r"lacks methods\.dagger\.schedule"),
        ("methods: {dagger: {schedule: 3}}\n", r"lacks methods\.dagger\.schedule"),
        ("methods: {dagger: {schedule: {kind: linear}}}\nenv: ${nowhere}\n", "config key"),
    ],
)
def test_load_params_refuses_a_bad_file_naming_it_and_leaves_it(tmp_path, content, named):
    path = tmp_path / "params.yaml"
    data = content if isinstance(content, bytes) else content.encode()
    path.write_bytes(data)
    with pytest.raises(ConfigError, match=named) as err:
        C.load_params(path)
    assert str(path) in str(err.value) or named == "config key"
    assert path.read_bytes() == data


def test_load_params_refuses_a_folder_for_a_file(tmp_path):
    path = tmp_path / "params.yaml"
    path.mkdir()
    with pytest.raises(ConfigError, match="is not readable YAML"):
        C.load_params(path)


def test_a_stage_ends_with_exit_2_on_a_malformed_params_file(tmp_path, monkeypatch, capsys):
    from pipeline import runner

    path = tmp_path / "params.yaml"
    path.write_text("methods: [\n")
    monkeypatch.setattr(runner, "load_params", lambda overrides=(): C.load_params(path, overrides))
    ran = []
    with pytest.raises(SystemExit) as exit_:
        runner.run_stage("seed", lambda ctx: ran.append(ctx), argv=[])
    assert exit_.value.code == 2 and not ran
    err = capsys.readouterr().err
    assert err.startswith("error: ") and str(path) in err and "not readable YAML" in err


def _threshold_file(tmp_path: Path, content: str) -> Path:
    path = tmp_path / "threshold" / "seed_1.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(content)
    return path


NEVER_FIRED = {"tau": None, "interventions": 0, "used": 0, "log": [],
               "note": "HG-DAgger's gate never fired in 4 epochs: the intervention log is empty, so this seed has no tau"}


@pytest.mark.parametrize(
    ("content", "named"),
    [
        ('{"tau": null, "interventions": 3, "used": 1, "note": "x"}', "tau is null, but the file does not say why"),
        ('{"tau": null, "interventions": 0}', "tau is null, but the file does not say why"),
        ('{"tau": null, "interventions": 0, "note": ""}', "tau is null, but the file does not say why"),
        ('{"tau": null, "interventions": false, "note": "never fired"}', "tau is null, but"),
        ('{"tau": "abc"}', "tau must be a finite number or null, got 'abc'"),
        ('{"tau": "0.3"}', "tau must be a finite number or null"),
        ('{"tau": true}', "tau must be a finite number or null, got True"),
        ('{"tau": [0.3]}', "tau must be a finite number or null"),
        ('{"tau": -0.2}', r"tau must lie in \(0, 1000\] .* got -0\.2"),
        ('{"tau": 0}', r"tau must lie in \(0, 1000\] .* got 0"),
        ('{"tau": 1e308}', r"tau must lie in \(0, 1000\] .* got 1e\+308"),
        ('{"tau": NaN}', "tau must be a finite number or null, got nan"),
        ('{"tau": Infinity}', "tau must be a finite number or null, got inf"),
        ('{"tau": -Infinity}', "tau must be a finite number or null"),
        ('{"tau": 1e400}', "tau must be a finite number or null, got inf"),
        ('{"interventions": 0}', "lacks tau"),
        ('[0.3]', "holds a list, not an object"),
        ('0.3', "holds a finite number, not an object"),
        ('{"tau": 0.3', "not valid JSON"),
        ("", "not valid JSON"),
    ],
)
def test_read_tau_refuses_a_bad_threshold_file_naming_it(tmp_path, content, named):
    path = _threshold_file(tmp_path, content)
    with pytest.raises(DataError, match=named) as err:
        read_tau(path, "threshold")
    message = str(err.value)
    assert message.startswith(f"{path}: ") and message.endswith("rerun the threshold stage")
    assert path.read_text() == content


def test_read_tau_reads_what_the_threshold_stage_writes(tmp_path, monkeypatch):
    from pipeline import threshold

    ctx = StageContext(OmegaConf.create({"protocol": {"epochs": 2}}), Artifacts(tmp_path).for_seed(1), show_progress=False)
    monkeypatch.setattr(StageContext, "rollout", lambda self, method, epoch: None)
    monkeypatch.setattr(threshold, "threshold_of", lambda setup, rollouts: None)  # the gate never fired
    threshold.run(ctx)
    assert json.loads(ctx.layout.threshold().read_text())["tau"] is None
    assert read_tau(ctx.layout.threshold(), "threshold") is None
    fit = SimpleNamespace(tau=0.0125, interventions=8, used=2, note="the last 25 %", log=[0.01, 0.015])
    monkeypatch.setattr(threshold, "threshold_of", lambda setup, rollouts: fit)
    threshold.run(ctx)
    assert read_tau(ctx.layout.threshold(), "threshold") == 0.0125
    write_json(ctx.layout.threshold(), {**NEVER_FIRED, "tau": 1000})
    assert read_tau(ctx.layout.threshold()) == 1000.0  # the bound itself is accepted
    with pytest.raises(MissingArtifact, match="run the threshold stage first"):
        read_tau(tmp_path / "threshold" / "seed_9.json", "threshold")


@pytest.mark.parametrize(
    ("types", "content", "named"),
    [
        ({"n": int}, '{"n": 2.5}', "n must be a whole number, got 2.5"),
        ({"n": int}, '{"n": true}', "n must be a whole number, got True"),
        ({"rate": float}, '{"rate": NaN}', "rate must be a finite number, got nan"),
        ({"name": str}, '{"name": 3}', "name must be a string, got 3"),
        ({"rows": list, "by": dict}, '{"rows": [], "by": []}', "by must be an object, got"),
        ({"ok": bool}, '{"ok": 1}', "ok must be true or false, got 1"),
        ({"x": (float, type(None))}, '{}', "lacks x"),
    ],
)
def test_read_json_checks_the_types_it_is_told(tmp_path, types, content, named):
    path = tmp_path / "a.json"
    path.write_text(content)
    with pytest.raises(DataError, match=named):
        read_json(path, "some", types=types)
    assert path.read_text() == content


def test_read_json_returns_what_passes_and_runs_its_check(tmp_path):
    path = tmp_path / "a.json"
    path.write_text('{"n": 2, "rate": 0.5, "name": "x", "none": null}')
    data = read_json(path, "some", keys=("name",), types={"n": int, "rate": float, "none": (float, type(None))})
    assert data == {"n": 2, "rate": 0.5, "name": "x", "none": None}
    with pytest.raises(DataError, match=r"a\.json: n is odd; rerun the some stage"):
        read_json(path, "some", check=lambda d: "n is odd" if d["n"] % 2 == 0 else None)
    folder = tmp_path / "b.json"
    folder.mkdir()
    with pytest.raises(DataError, match="b.json: unreadable"):
        read_json(folder, "some")


@pytest.fixture
def earlier(tmp_path):
    """An artifact already in place, which a refused write must leave as it is."""
    path = tmp_path / "outputs" / "seed" / "datasets" / "seed_1.npz"
    write_bytes(path, b"earlier")
    return path


def _left_alone(path: Path) -> None:
    assert path.read_bytes() == b"earlier"
    assert sorted(p.name for p in path.parent.iterdir()) == [path.name]  # no temporary file left


@pytest.mark.parametrize("where", ["mkdir", "mkstemp", "write", "replace"])
def test_a_refused_write_is_a_storage_error_naming_the_path(earlier, monkeypatch, where):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    if where == "mkdir":
        monkeypatch.setattr(Path, "mkdir", refuse)
    elif where == "mkstemp":
        monkeypatch.setattr(tempfile, "mkstemp", refuse)
    elif where == "write":
        monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(OSError(28, "No space left on device")))
    else:
        monkeypatch.setattr(os, "replace", refuse)
    with pytest.raises(StorageError, match=rf"^cannot write {earlier}: (Permission denied|No space left on device)$"):
        write_bytes(earlier, b"new")
    monkeypatch.undo()
    _left_alone(earlier)


def test_a_file_where_the_folder_should_be_is_a_storage_error(tmp_path):
    blocker = tmp_path / "outputs"
    blocker.write_text("not a folder")
    with pytest.raises(StorageError, match="cannot write .*outputs/threshold/seed_1.json"):
        write_json(blocker / "threshold" / "seed_1.json", {"tau": 0.1})
    assert blocker.read_text() == "not a folder"


def test_an_interrupted_write_keeps_the_earlier_artifact_and_is_not_wrapped(earlier, monkeypatch):
    monkeypatch.setattr(os, "fsync", lambda fd: (_ for _ in ()).throw(KeyboardInterrupt()))
    with pytest.raises(KeyboardInterrupt):
        write_bytes(earlier, b"new")
    monkeypatch.undo()
    _left_alone(earlier)


def test_a_stage_that_cannot_write_ends_with_exit_2(tmp_path, monkeypatch, capsys):
    from pipeline.runner import run_guarded

    (tmp_path / "metrics").write_text("in the way")
    monkeypatch.setenv("HGD_JOBS", "1")
    cfg = OmegaConf.create({"protocol": {"seeds": [1]}})
    with pytest.raises(SystemExit) as exit_:
        run_guarded([("seed", lambda ctx: {"n": 1}, {})], cfg, Artifacts(tmp_path), show_progress=False)
    assert exit_.value.code == 2
    assert f"error: cannot write {tmp_path / 'metrics' / 'seed.json'}" in capsys.readouterr().err
    assert issubclass(StorageError, HgdError)


# --------------------------------------------------------------------------
# 5. a group choice on a stage's command line; Hydra's list of options
# --------------------------------------------------------------------------

GROUP_CHOICES = ["env=default", "expert=ideal", "novice=default", "method=dagger", "schedule=linear",
                 "protocol=smoke", "eval=smoke", "tracking=server", "+schedule=linear"]


@pytest.mark.parametrize("choice", GROUP_CHOICES)
def test_a_group_choice_is_refused_by_load_params_naming_the_alternative(tmp_path, choice):
    plain = choice.lstrip("+")
    expected = f"{choice} is a group choice: compose it into params.yaml with `python -m pipeline.params {plain}`"
    with pytest.raises(ConfigError) as err:
        C.load_params(tmp_path / "absent.yaml", [choice])  # refused before the file is read
    assert str(err.value) == expected


def test_the_groups_are_the_folders_of_conf():
    assert C.config_groups() == ("env", "eval", "expert", "method", "novice", "protocol", "schedule", "tracking")


def test_a_stage_given_a_group_choice_ends_with_exit_2(capsys):
    from pipeline.runner import run_stage

    ran = []
    with pytest.raises(SystemExit) as exit_:
        run_stage("rollout", lambda ctx, **kw: ran.append(kw), argv=["method=dagger", "epoch=3", "schedule=linear"],
                  takes=("method", "epoch"))
    assert exit_.value.code == 2 and not ran
    assert capsys.readouterr().err == ("error: schedule=linear is a group choice: compose it into params.yaml with "
                                       "`python -m pipeline.params schedule=linear`\n")


@pytest.mark.parametrize(("argv", "named"), [
    (["method=bc", "epoch=1", "epoch=2"], "epoch is given twice"),
    (["method=bc", "epoch=1", "novice.members=3", "novice.members=4"], "novice.members is given twice"),
    (["method=bc", "epoch=1", "method.name=dagger"], "method.name=dagger: the stage's method is its method="),
    (["method=bc", "epoch=1", "seed=7"], "seed=7: a stage runs every training seed"),
    (["method=bc", "epoch=1", "protocol.seeds=[7]"], r"protocol.seeds=\[7\]: a stage writes every seed"),
])
def test_a_stage_argument_that_cannot_apply_is_refused_before_any_work(capsys, argv, named):
    """Each of these was once ignored or misapplied (a repeated key took its last value; seed= was
    ignored; method.name= lost to method=; protocol.seeds= wrote one seed into the DVC outputs)."""
    from pipeline.runner import run_stage

    ran = []
    with pytest.raises(SystemExit) as exit_:
        run_stage("rollout", lambda ctx, **kw: ran.append(kw), argv=argv, takes=("method", "epoch"))
    assert exit_.value.code == 2 and not ran
    assert re.search(named, capsys.readouterr().err)


def test_a_mapping_for_a_group_still_merges_as_keys(tmp_path):
    path = _params_file(tmp_path)
    cfg = C.load_params(path, ["env={lane_width: 3.5}", "methods.dagger.schedule.decay=0.7"])
    assert cfg.env.lane_width == 3.5 and cfg.methods.dagger.schedule.decay == 0.7 and cfg.env.road_length == W.road_length


@pytest.mark.parametrize(
    ("override", "named"),
    [("env.lane_width=[1,", "overrides env.lane_width=\\[1,: while parsing"), ("env.lane_width=true", "env.lane_width"),
     ("+env.x=1", r"^config key 'env\.x': Key 'x' not in"), ("~env.lane_width", "must look like key=value")],
)
def test_a_malformed_override_is_a_config_error(tmp_path, override, named):
    with pytest.raises(ConfigError, match=named):
        C.load_params(_params_file(tmp_path), [override])


HUGE = "9" * 5000  # more digits than Python converts to an int (its ValueError, not Hydra's or OmegaConf's)
REFUSED_VALUES = [  # (override, what the message names): a value hgd would otherwise have coerced or ignored
    ("env.terminate_on_collision=1", r"^config key 'env\.terminate_on_collision' is true or false, got '?1'?$"),
    ("novice.bootstrap=2", r"^config key 'novice\.bootstrap' is true or false, got '?2'?$"),
    ("expert.driver.max_steering=1.5", r"'expert\.driver\.max_steering' is 1\.5 rad, beyond .* env\.max_steering = 0\.5"),
    ("tracking.experiment=''", r"'tracking\.experiment' must name an MLflow experiment"),
    ("tracking.uri=5", r"'tracking\.uri' must be an MLflow tracking URI .*, got '5'$"),
    (f"env.lane_width={HUGE}", r"env\.lane_width=9{100}.*\(5015 characters\): Exceeds the limit"),
]


@pytest.mark.parametrize(("override", "named"), REFUSED_VALUES, ids=lambda x: x[:40])
def test_a_value_that_would_be_coerced_or_cannot_apply_is_refused_by_both_ways_in(tmp_path, override, named):
    with pytest.raises(ConfigError, match=named):
        C.compose([override])
    with pytest.raises(ConfigError, match=named.replace("'?", "")):
        C.load_params(_params_file(tmp_path), [override])


@pytest.mark.parametrize("jobs", ["abc", "-1", "2.5", "²"])
def test_a_worker_count_that_is_not_a_whole_number_is_refused_naming_it(monkeypatch, tmp_path, jobs):
    monkeypatch.setenv("HGD_JOBS", jobs)
    with pytest.raises(ConfigError, match=f"^HGD_JOBS must be a whole number .*got '{re.escape(jobs)}'$"):
        run_seeds(lambda ctx: {}, C.compose(["protocol=smoke"]), Artifacts(tmp_path), {})


def test_a_schedule_key_its_kind_does_not_read_is_refused_by_both_ways_in(tmp_path):
    named = r"methods\.dagger\.schedule\.decay: the linear schedule does not read it \(it reads initial, final\)$"
    with pytest.raises(ConfigError, match=named):
        C.compose(["schedule=linear", "methods.dagger.schedule.decay=0.7"])
    with pytest.raises(ConfigError, match=named):  # a hand edit of params.yaml's kind keeps exponential's decay
        C.load_params(_params_file(tmp_path), ["methods.dagger.schedule.kind=linear"])
    assert C.compose(["schedule=linear", "methods.dagger.schedule.final=0.2"]).methods.dagger.schedule.final == 0.2
    assert C.load_params(_params_file(tmp_path), ["methods.dagger.schedule.decay=0.6"]).methods.dagger.schedule.decay == 0.6


def test_a_true_or_false_setting_takes_true_and_false():
    assert C.compose(["env.terminate_on_collision=true", "novice.bootstrap=false"]).env.terminate_on_collision is True


def test_compose_keeps_hydras_list_of_options():
    with pytest.raises(ConfigError) as err:
        C.compose(["schedule=lineaar"])
    assert str(err.value) == ("In 'config': Could not find 'schedule/lineaar'. "
                              "Available options in 'schedule': constant, exponential, linear")
    with pytest.raises(ConfigError, match=r"Could not override 'schedulee'\. To append to your config use"):
        C.compose(["schedulee=linear"])


def test_a_collection_cut_short_by_its_step_budget_says_so(capsys):
    from pipeline.runner import warn_short

    warn_short("seed", 3, 50, 300, "protocol.max_seed_steps", 50)
    assert capsys.readouterr().err == ("warning: seed (seed 3): 50 of the 300 labels asked: protocol.max_seed_steps=50 "
                                       "steps ended the collection first\n")
    warn_short("seed", 3, 300, 300, "protocol.max_seed_steps", 400)
    assert capsys.readouterr().err == ""


def _square(seed: int) -> int:
    return seed * seed


@pytest.mark.parametrize("jobs", [1, 2])
def test_every_seed_that_ends_is_counted_once_for_the_progress_bar(jobs):
    """Parallel seeds show one bar of seeds done (pipeline.runner.run_seeds): run_all tells it each end."""
    from pipeline.base.workers import run_all

    ended = []
    assert run_all(_square, [3, 1, 2], jobs, done=lambda: ended.append(1)) == {3: 9, 1: 1, 2: 4}
    assert len(ended) == 3
