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
    labels, labelled, control = {}, {}, {}
    for name, gate in gates.items():
        labels[name], labelled[name], control[name] = label_states(tiny_world, tiny_setup, tiny_seed, gate, rows, layout)
    reference = labels["bc"]  # the person in control at every step: full authority throughout
    assert labelled["bc"].all()
    for name in ("hgdagger", "thriftydagger"):
        mask = labelled[name]
        assert 0 < mask.sum() < len(mask), name  # the gate hands control back and forth
        assert (labels[name][mask] == reference[mask]).all(), name  # bit for bit: the same person, the same label
    # DAgger's person labels every step, driving only half of them: their authority falls and their
    # corrections grow (hgd.experts.human), the degradation the paper hypothesises; EnsembleDAgger's
    # labels every visited state too, driving only where the novice's tests fail
    for name in ("dagger", "ensembledagger"):
        assert labelled[name].all(), name
        steering = np.abs(labels[name][:, 0] - reference[:, 0])
        assert steering.max() > 1e-3, name
    assert (np.abs(labels["dagger"][:, 0] - reference[:, 0]) > 1e-9).mean() > 0.5
    assert 0 < control["ensembledagger"].sum() < len(rows)


def label_states(world, setup, seed, gate, rows, layout):
    """The person's label, whether it is labelled and who drove at each of `rows`' states under `gate`."""
    person = make_expert(world, setup)  # the paper-faithful simulated person
    person.reset(derive_seed(seed, 1, 0, 1))
    gate.reset(7)
    observe = getattr(gate, "observe", None)
    out, kept, drove = [], [], []
    for obs, state, novice, doubt in zip(rows.obs, rows.state, rows.novice_action, rows.doubt):
        action, decision = expert_step(person, gate, observe, tuple(state), layout, obs, tuple(novice), float(doubt))
        out.append(action)
        kept.append(decision.labelled)
        drove.append(decision.expert_in_control)
    return np.array(out), np.array(kept), np.array(drove)


class ScriptedCoin(CoinFlipGate):
    """DAgger's coin, made to come up `expert` as told, step by step."""

    def __init__(self, expert: np.ndarray) -> None:
        self.expert = expert  # before CoinFlipGate's __init__, which resets
        super().__init__(0.5)

    def reset(self, seed: int) -> None:
        super().reset(seed)
        draws = iter(self.expert.tolist())
        self.rng = type("Draws", (), {"random": lambda _: 0.0 if next(draws) else 1.0})()


def test_ensembledagger_and_dagger_label_alike_where_the_same_one_drives(tiny_world, tiny_setup, tiny_novice,
                                                                         tiny_seed):
    run = epoch_rollout(tiny_world, tiny_setup, MethodSetup("hgdagger"), tiny_novice, 1, labels=10_000, max_steps=3_000,
                        seed=tiny_seed)
    rows = run.select(run.rollout == 0)
    sim = WeaveSim(world=tiny_world)
    sim.reset(seed=int(rows.seed[0]))
    ensemble = EnsembleDAggerGate(tau_doubt=float(np.median(rows.doubt)), tau_discrepancy=0.05)
    labels_e, labelled_e, drove = label_states(tiny_world, tiny_setup, tiny_seed, ensemble, rows, sim.layout)
    assert labelled_e.all() and 0 < drove.sum() < len(drove)  # every state labelled; control back and forth
    # DAgger's coin, made to fall as EnsembleDAgger's tests did: the same person, told the same at each step
    labels_d, labelled_d, drove_d = label_states(tiny_world, tiny_setup, tiny_seed, ScriptedCoin(drove), rows,
                                                 sim.layout)
    assert labelled_d.all() and (drove_d == drove).all()
    assert (labels_e == labels_d).all()  # bit for bit, at the novice's steps (a label without control) as well
    # neither in control at any step (beta 0; thresholds no state fails): the same labels again, and
    # over-corrected against the person's own labels in control (authority falls under both alike)
    never_e = label_states(tiny_world, tiny_setup, tiny_seed, EnsembleDAggerGate(1e6, 1e6), rows, sim.layout)
    never_d = label_states(tiny_world, tiny_setup, tiny_seed, CoinFlipGate(0.0), rows, sim.layout)
    always = label_states(tiny_world, tiny_setup, tiny_seed, ExpertOnlyGate(), rows, sim.layout)
    assert not never_e[2].any() and not never_d[2].any() and never_e[1].all() and never_d[1].all()
    assert (never_e[0] == never_d[0]).all()
    assert np.abs(never_e[0][:, 0] - always[0][:, 0]).max() > 1e-3
