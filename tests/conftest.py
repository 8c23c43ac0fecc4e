"""Fixtures shared by the test modules: one tiny world, its seed data and N_1, and env factories.

Session-scoped (under pytest-xdist: once per worker), so the tiny novice is collected and
trained once, not once per module. The tiny protocol:

  tiny_world           WorldConfig(road_length=300): a road takes ~660 steps
  tiny_seed            21, the training seed
  tiny_setup           ExpertSetup(): pi_H with HumanConfig() (the paper-faithful person, the
                       `human` preset's values), the default gate
  tiny_ensemble        EnsembleConfig(members=3, hidden=(16,), max_epochs=5): trains in ~0.1 s
  tiny_seed_data       D_BC: 300 expert-only labels (collect_seed_data, epoch 0)
  tiny_novice          N_1: tiny_ensemble fitted on D_BC with the protocol's seed for it
                       (training_seed(tiny_seed, None, 0)), exactly as run_method's first novice

ideal_human is the person of the `ideal` preset, composed from conf/expert/ideal.yaml (its one
description: hgd has no presets), for the tests that want a person without imperfections.

Shared objects are read-only (the Ensemble is immutable; the seed data's arrays are made
non-writeable here), so no test can change what another one sees.

synthetic_records(n, **columns) builds n labelled rows of zeros with some columns given.
epoch_rollout(world, setup, method, novice, epoch, labels=, max_steps=, seed=, inputs=) is one epoch's
rollouts as the pipeline's rollout stage makes them: the method's gate (make_gate, `inputs` as its
needs name), then rollout_epoch on a RunConfig of those budgets.
eval_config(base=None, **settings) is EvalConfig (or `base`) with `settings` replaced, a section's
keys written section__key (final__starts=7, drive_s=9.0).
store_runs(db) reads every run of a SQLite MLflow store (status, times, tags, params, metrics);
mlflow_db is a test's temporary store's path.

make_sim(world=None, **fields) and make_env(world=None, **fields) build a bare WeaveSim or
the gymnasium env `hgd/Weave-v0` (unwrapped: a WeaveEnv) on `world` (default: the paper's
WorldConfig()) with `fields` replaced; make_sim(state_only=True) skips the observation, for
drives by the scripted or simulated expert (three times faster).
"""

from __future__ import annotations

import pipeline  # noqa: F401, I001 -- first: pins the CPU code paths before numpy and torch load (pipeline.base.cpu)

import dataclasses
import shutil
import sqlite3
import subprocess
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pytest

from hgd.algorithms.records import COLUMNS, Records
from hgd.evaluation.config import EvalConfig
from hgd.experts.human import HumanConfig
from hgd.novice.ensemble import Ensemble, EnsembleConfig
from hgd.protocol import (
    ExpertSetup,
    MethodSetup,
    ProtocolConfig,
    RunConfig,
    collect_seed_data,
    make_gate,
    rollout_epoch,
    train_novice,
    training_seed,
)
from hgd.world.config import WorldConfig
from hgd.world.sim import WeaveSim

REPO = Path(__file__).resolve().parent.parent  # the repository's root

if TYPE_CHECKING:  # highway-env is imported by the env's first gym.make, not by every test session
    from hgd.world.env import WeaveEnv


def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """The slow end-to-end tests first, the longest (`slow(seconds=...)`, a rough figure) at the
    head. Under `-n 2 --maxschedchunk 1` (scripts/test.sh) xdist gives each worker two tests to
    start with and tops its queue up to two, one test at a time, as it finishes them: so the
    longest run starts at once on one core (with one short test queued behind it), the other slow
    runs go to the other core, and the many short tests fill in around them instead of leaving
    one long run to the end."""
    def order(item: pytest.Item) -> tuple[bool, float]:
        slow = item.get_closest_marker("slow")
        return slow is None, -(slow.kwargs.get("seconds", 0) if slow else 0)

    items.sort(key=order)  # stable: file order otherwise


def synthetic_records(n: int, **columns: np.ndarray) -> Records:
    """n rows of zeros, labelled (labelled=True), with the given columns replaced (a plain function, for
    module helpers too: `from conftest import synthetic_records`)."""
    values = {name: np.zeros((n, *shape), dtype) for name, (dtype, shape) in COLUMNS.items()}
    values["labelled"] = np.ones(n, bool)
    values.update(columns)
    return Records(**values)


class TableNovice:
    """A stub N_1: action = the given rows, doubt = obs[:, 0], trained with `config` (its held-out rows)."""

    def __init__(self, actions: np.ndarray, config: EnsembleConfig | None = None) -> None:
        self.actions, self.config = actions, config or EnsembleConfig(validation_fraction=0.2, seed=3)

    def act_and_doubt(self, obs: np.ndarray):
        return self.actions, np.asarray(obs, np.float64)[:, 0]


def stub_seed_data(n: int = 50) -> tuple[Records, TableNovice]:
    """D_BC of n rows whose doubt (obs[:, 0]) is (i + 1) / n, and a stub N_1 off its labels by 0.1 (even
    rows) or 0.3 (odd rows) in steering, its fit's held-out rows those of validation_fraction 0.2, seed 3
    (a plain function: `from conftest import stub_seed_data`)."""
    obs = np.zeros((n, 7), np.float32)
    obs[:, 0] = (np.arange(n) + 1) / n
    labels = np.tile(np.float32([0.0, 4.5]), (n, 1))
    actions = labels.astype(np.float64)
    actions[:, 0] = np.where(np.arange(n) % 2 == 0, 0.1, 0.3)
    return synthetic_records(n, obs=obs, expert_action=labels), TableNovice(actions)


def epoch_rollout(world: WorldConfig, setup: ExpertSetup, method: MethodSetup, novice: object, epoch: int, *,
                  labels: int, max_steps: int, seed: int, inputs: dict | None = None) -> Records:
    """One epoch's rollouts: the method's gate from make_gate (with `inputs`), then rollout_epoch, on a
    protocol of `labels` labels in at most `max_steps` steps (a plain function: `from conftest import
    epoch_rollout`)."""
    run = RunConfig(world, setup, ProtocolConfig(labels_per_epoch=labels, max_steps_per_epoch=max_steps), seed)
    return rollout_epoch(run, make_gate(world, setup, method, epoch, inputs), novice, epoch)  # type: ignore[arg-type]


def repo_copy(dest: Path) -> Path:
    """A scratch copy of the repository's tracked and untracked, not ignored files in `dest`, without the
    outputs but the study's summary and without any dvc.lock, as a fresh git repository (a plain function:
    `from conftest import repo_copy`)."""
    files = subprocess.run(["git", "ls-files", "-co", "--exclude-standard"], cwd=REPO, capture_output=True, text=True,
                           check=True).stdout.split()
    for name in files:
        if name.startswith("outputs/") and not name.endswith(".gitignore") and name != "outputs/study/study.json":
            continue  # the study's summary is a committed input of the report (its "Where the claims hold")
        src = REPO / name
        if src.is_file():
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    for lock in dest.rglob("dvc.lock"):  # the root one and each method's
        lock.unlink()
    subprocess.run(["git", "init", "-q"], cwd=dest, check=True)
    return dest
def eval_config(base: EvalConfig | None = None, **settings: object) -> EvalConfig:
    """`base` (default EvalConfig()) with `settings` replaced: a top-level key by its name, a section's
    key as section__key (final__starts=7 sets eval.final.starts); a plain function: `from conftest import
    eval_config`."""
    base = base or EvalConfig()
    top: dict[str, object] = {}
    sections: dict[str, dict[str, object]] = {}
    for key, value in settings.items():
        section, _, name = key.rpartition("__")
        if section:
            sections.setdefault(section, {})[name] = value
        else:
            top[name] = value
    for section, values in sections.items():
        top[section] = dataclasses.replace(getattr(base, section), **values)
    return dataclasses.replace(base, **top)


def store_runs(db: Path) -> dict[str, dict]:
    """Every run of the SQLite MLflow store `db`, by run id: name, status, start and end (ms), tags,
    params and metrics ({key: [(step, value), ...]}), read from its tables (a plain function:
    `from conftest import store_runs`)."""
    with sqlite3.connect(db) as con:
        runs = {r: {"name": n, "status": s, "start": a, "end": e, "tags": {}, "params": {}, "metrics": {}}
                for r, n, s, a, e in con.execute("select run_uuid, name, status, start_time, end_time from runs")}
        for table in ("tags", "params"):
            for r, k, v in con.execute(f"select run_uuid, key, value from {table}"):  # noqa: S608 - our table names
                runs[r][table][k] = v
        for r, k, step, v in con.execute("select run_uuid, key, step, value from metrics order by step"):
            runs[r]["metrics"].setdefault(k, []).append((step, v))
    return runs


@pytest.fixture
def mlflow_db(tmp_path: Path) -> Path:
    """Where a test's temporary SQLite MLflow store lives (created by the first Tracker that connects:
    uri f"sqlite:///{mlflow_db}")."""
    return tmp_path / "mlflow.db"


def _world(world: WorldConfig | None, fields: dict) -> WorldConfig:
    base = WorldConfig() if world is None else world
    return dataclasses.replace(base, **fields) if fields else base


class StateOnlySim(WeaveSim):
    """A WeaveSim that skips the novice's observation (reset and step return None for it): the
    same physics, events and roads, for drives by pi_H, which reads the state and the layout.
    The observation is most of a step's cost (hgd.world.observation.observe)."""

    def observe(self) -> None:  # type: ignore[override]
        return None


@pytest.fixture(scope="session")
def make_sim() -> Callable[..., WeaveSim]:
    """make_sim(world=None, *, state_only=False, **fields) -> a WeaveSim (what the rollout loop and
    the evaluation drive); state_only: a StateOnlySim, for drives that never read an observation."""

    def make(world: WorldConfig | None = None, *, state_only: bool = False, **fields) -> WeaveSim:
        return (StateOnlySim if state_only else WeaveSim)(world=_world(world, fields))

    return make


@pytest.fixture(scope="session")
def make_env() -> Callable[..., WeaveEnv]:
    """make_env(world=None, **fields) -> gym.make("hgd/Weave-v0", world=...).unwrapped."""

    import gymnasium as gym

    import hgd

    def make(world: WorldConfig | None = None, **fields) -> WeaveEnv:
        return gym.make(hgd.ENV_ID, world=_world(world, fields)).unwrapped

    return make


@pytest.fixture(scope="session")
def tiny_world() -> WorldConfig:
    return WorldConfig(road_length=300)


@pytest.fixture(scope="session")
def tiny_seed() -> int:
    return 21


@pytest.fixture(scope="session")
def tiny_setup() -> ExpertSetup:
    return ExpertSetup()


@pytest.fixture(scope="session")
def ideal_human() -> HumanConfig:
    from pipeline.base.config import (
        preset_human,  # Hydra's compose, only for the tests that ask
    )

    return preset_human("ideal")


@pytest.fixture(scope="session")
def tiny_ensemble() -> EnsembleConfig:
    return EnsembleConfig(members=3, hidden=(16,), max_epochs=5)


@pytest.fixture(scope="session")
def tiny_seed_data(tiny_world: WorldConfig, tiny_setup: ExpertSetup, tiny_seed: int) -> Records:
    """D_BC of the tiny protocol: 300 labels of expert-only driving (epoch 0), read-only."""
    data = collect_seed_data(tiny_world, tiny_setup, 300, tiny_seed)
    for name in COLUMNS:
        getattr(data, name).flags.writeable = False
    return data


@pytest.fixture(scope="session")
def tiny_novice(tiny_seed_data: Records, tiny_ensemble: EnsembleConfig, tiny_seed: int, tiny_world: WorldConfig
                ) -> Ensemble:
    """N_1 of the tiny protocol, trained on tiny_seed_data."""
    config = dataclasses.replace(tiny_ensemble, seed=training_seed(tiny_seed, None, 0))
    novice, _ = train_novice(tiny_seed_data, config, world=tiny_world)
    return novice
