"""One person model under every gate (issue 22): the simulated person's label at a state, once in
control, is the same whichever gate put them there; their labels are over-corrected only where they
label without driving (DAgger's coin)."""

from __future__ import annotations

import numpy as np

from conftest import epoch_rollout
from hgd.algorithms.gates import CoinFlipGate, ExpertOnlyGate, HumanGatedGate
from hgd.algorithms.robot import EnsembleDAggerGate, RobotGateConfig
from hgd.algorithms.rollout import derive_seed, expert_step
from hgd.algorithms.thrifty import ThriftyDAggerGate, Thresholds
from hgd.protocol import MethodSetup, make_expert
from hgd.world.sim import WeaveSim


class ConstantCritic:
    def safety_one(self, obs: np.ndarray, act) -> float:
        return 0.9


def test_the_same_person_labels_the_same_states_alike_under_every_gate(tiny_world, tiny_setup, tiny_novice, tiny_seed):
    # the states: the first road of an HG-DAgger epoch (the novice drives, the person takes over where unsafe)
    run = epoch_rollout(tiny_world, tiny_setup, MethodSetup("hgdagger"), tiny_novice, 1, labels=10_000, max_steps=3_000,
                        seed=tiny_seed)
    rows = run.select(run.rollout == 0)
    sim = WeaveSim(world=tiny_world)
    sim.reset(seed=int(rows.seed[0]))
    layout = sim.layout
    middle = float(np.median(rows.doubt))
    gates = {
        "bc": ExpertOnlyGate(),
        "hgdagger": HumanGatedGate(tiny_world, tiny_setup.gate),
        "ensembledagger": EnsembleDAggerGate(tau_doubt=middle, tau_discrepancy=0.05),
        "thriftydagger": ThriftyDAggerGate(Thresholds(novelty=middle, risk_takeover=0.5, risk_handback=0.5,
                                                      agreement=1e-4), ConstantCritic(), RobotGateConfig()),
        "dagger": CoinFlipGate(0.5),
    }
    labels, labelled = {}, {}
    for name, gate in gates.items():
        person = make_expert(tiny_world, tiny_setup)  # the paper-faithful simulated person
        person.reset(derive_seed(tiny_seed, 1, 0, 1))
        gate.reset(7)
        observe = getattr(gate, "observe", None)
        out, kept = [], []
        for obs, state, novice, doubt in zip(rows.obs, rows.state, rows.novice_action, rows.doubt):
            action, decision = expert_step(person, gate, observe, tuple(state), layout, obs, tuple(novice), float(doubt))
            out.append(action)
            kept.append(decision.labelled)
        labels[name], labelled[name] = np.array(out), np.array(kept)
    reference = labels["bc"]  # the person in control at every step: full authority throughout
    assert labelled["bc"].all()
    for name in ("hgdagger", "ensembledagger", "thriftydagger"):
        mask = labelled[name]
        assert 0 < mask.sum() < len(mask), name  # the gate hands control back and forth
        assert (labels[name][mask] == reference[mask]).all(), name  # bit for bit: the same person, the same label
    # DAgger's person labels every step, driving only half of them: their authority falls and their
    # corrections grow (hgd.experts.human), the degradation the paper hypothesises
    assert labelled["dagger"].all()
    steering = np.abs(labels["dagger"][:, 0] - reference[:, 0])
    assert steering.max() > 1e-3 and (steering > 1e-9).mean() > 0.5
