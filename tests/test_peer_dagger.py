"""docs/peer_dagger.py: imitation's DAgger through hgd's wrappers on the protocol's roads, beside hgd's DAgger."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from conftest import epoch_rollout
from hgd.algorithms.schedules import ConstantSchedule, ExponentialSchedule, LinearSchedule
from hgd.errors import ConfigError
from hgd.protocol import MethodSetup

# found, not imported: importing imitation here would put it in sys.modules for every test of this worker
pytestmark = pytest.mark.skipif(any(importlib.util.find_spec(m) is None for m in ("imitation", "datasets", "jsonpickle")),
                                reason="scripts/setup.sh installs imitation's DAgger and its requirements")

ROOT = Path(__file__).resolve().parents[1]


def _module():
    spec = importlib.util.spec_from_file_location("peer_dagger", ROOT / "docs" / "peer_dagger.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


peer = _module()


def test_the_paper_schedule_is_imitations_exponential_one():
    """beta_i = 0.85 * 0.85**(i - 1) = 0.85**i, imitation's ExponentialBetaSchedule(0.85) at round i."""
    from imitation.algorithms.dagger import ExponentialBetaSchedule

    decay = peer.peer_decay(ExponentialSchedule())
    assert decay == 0.85
    for i in range(1, 6):
        assert ExponentialBetaSchedule(decay)(i) == pytest.approx(ExponentialSchedule()(i)) == pytest.approx(0.85**i)
    for other in (ExponentialSchedule(initial=0.9, decay=0.85), LinearSchedule(), ConstantSchedule()):
        with pytest.raises(ConfigError, match="methods.dagger.schedule"):
            peer.peer_decay(other)


def test_the_scaler_maps_each_feature_range_onto_minus_one_one(tiny_world):
    from hgd.world.observation import feature_ranges

    scale = peer.scaler(tiny_world)[0]
    low, high = feature_ranges(tiny_world)
    np.testing.assert_allclose(scale(np.stack([low, high, (low + high) / 2])),
                               [[-1.0] * 7, [1.0] * 7, [0.0] * 7], atol=1e-6)
    # y = 1.5 m on a road of half width 3 m (two 3 m lanes): 0.5
    assert tiny_world.half_width == 3.0 and scale(np.array([1.5, 0, 0, 0, 0, 0, 0]))[0] == pytest.approx(0.5)


def test_with_beta_one_a_round_is_our_collect_step_for_step(tiny_world, tiny_setup, tiny_seed, tiny_seed_data,
                                                             tiny_novice):
    """decay 1 (beta = 1, the expert drives): imitation's round 1 holds the steps our rollout_epoch takes in
    epoch 1 (the same road, the same person's labels), cut at the budget; D_BC is round 0 whole."""
    run = peer.imitation_dagger(tiny_seed_data, tiny_world, tiny_setup, epochs=1, labels=120, decay=1.0,
                                seed=tiny_seed, bc_epochs=1)
    assert run.labels == [300, 420]
    assert sum(len(t.acts) for t in run.demos[0]) == 300
    (trajectory,) = run.demos[1]  # one road: 120 steps end before the road's 660 or so
    ours = epoch_rollout(tiny_world, tiny_setup, MethodSetup("dagger", ConstantSchedule(1.0)), tiny_novice, 1,
                         labels=120, max_steps=10_000, seed=tiny_seed)
    assert len(ours) == len(trajectory.acts) == 120 and ours.expert_in_control.all()
    np.testing.assert_array_equal(trajectory.obs[:-1], peer.scaler(tiny_world)[0](ours.obs))
    # imitation keeps the expert's float64 pair it executed, Records its float32 copy
    np.testing.assert_array_equal(trajectory.acts.astype(np.float32), ours.expert_action)
    scaled_bc = np.concatenate([t.obs[:-1] for t in run.demos[0]])
    np.testing.assert_array_equal(np.sort(scaled_bc, axis=0), np.sort(peer.scaler(tiny_world)[0](tiny_seed_data.obs),
                                                                      axis=0))
    action = run.policy(tiny_seed_data.obs[0])
    assert action.shape == (2,) and np.isfinite(action).all()


def test_the_script_compares_both_on_a_tiny_protocol(tmp_path, capsys):
    """Both methods, one seed, D_BC 300 labels, 1 epoch of 100, 2 test starts: labels, wall times, figures."""
    out = tmp_path / "peer.json"
    assert peer.main(["--seeds", "3", "--seed-labels", "300", "--labels", "100", "--epochs", "1", "--starts", "2",
                      "--bc-epochs", "1", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert result["seeds"] == [3] and result["bc_epochs"] == 1
    (row,) = result["per_seed"]
    assert row["ours"]["labels"] == row["imitation"]["labels"] == [300, 400]
    assert row["ours"]["matches_committed"] is None  # not the paper protocol: nothing to check against
    for who in ("ours", "imitation"):
        assert row[who]["wall_s"] > 0 and result["mean"][who]["wall_s"] == row[who]["wall_s"]
        assert row[who]["final"]["samples"] > 0
        for key in peer.KEYS:
            assert result["mean"][who][key] == row[who]["final"][key]
    assert "seed 3: ours" in capsys.readouterr().out


@pytest.mark.slow
def test_one_paper_seed_reproduces_our_committed_dagger(tmp_path):
    """The paper protocol on seed 5: our in-process DAgger drives the committed figures exactly, and imitation's
    aggregate grows as ours (10,000 + 5 x 2,000 labels)."""
    if not peer.RESULTS.exists():
        pytest.skip("no committed outputs/report/results.json")
    out = tmp_path / "peer.json"
    assert peer.main(["--seeds", "5", "--out", str(out)]) == 0
    (row,) = json.loads(out.read_text())["per_seed"]
    assert row["ours"]["matches_committed"] is True
    assert row["imitation"]["labels"] == row["ours"]["labels"] == [10_000, 12_000, 14_000, 16_000, 18_000, 20_000]
