"""A sixth method is its registry entry (with its Need), its gate module, its conf file and its test:
in a scratch copy of the repository, a robot-gated method whose gate reads an input no other gate
reads (the dataset D that N_i was trained on) runs through the smoke DVC job, a one-condition smoke
study and the report, drawn in its own colour, with no other file touched."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from conftest import repo_copy

GATE = '''"""DoubtGate: the expert drives while N_i's doubt exceeds a limit set from |D|, the dataset N_i was trained on."""

from __future__ import annotations

from hgd.algorithms.gates import Decision, cause_bit
from hgd.algorithms.records import Records


class DoubtGate:
    needs_novice = True

    def __init__(self, dataset: Records) -> None:
        self.limit = 0.02 * (1.0 + 1_000.0 / max(dataset.n_labels, 1))  # fewer labels, a looser novice
        self.doubt, self.driving = 0.0, False

    def reset(self, seed: int) -> None:
        self.driving = False

    def observe(self, obs, novice_action, doubt, expert_action) -> None:
        self.doubt = float(doubt)

    def decide(self, state, layout) -> Decision:
        takeover = self.doubt > self.limit and not self.driving
        self.driving = self.doubt > self.limit
        return Decision(expert_in_control=self.driving, labelled=self.driving, takeover=takeover, attending=True,
                        cause=cause_bit("doubt") if takeover else 0)
'''

ENTRY = '''
TRAINING_DATA = Need("training_data", Artifact.DATASET, Epochs.PREVIOUS, "the dataset D N_i was trained on")


def _doubt_gate(c: GateContext) -> Gate:
    from hgd.algorithms.doubt_gate import DoubtGate

    return DoubtGate(c[TRAINING_DATA])


REGISTRY["doubtgate"] = Method("doubtgate", "DoubtGate", _doubt_gate, False, 6,
                               "robot-gated: the expert drives while N_i's doubt exceeds a limit set by |D|",
                               Style("#9400d3", "X"), frozenset({TRAINING_DATA}), causes=("doubt",))
ALL_METHODS = tuple(REGISTRY)
'''

METHODS = ["bc", "dagger", "hgdagger", "doubtgate"]


def _run(repo: Path, *args: str) -> subprocess.CompletedProcess:
    env = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}", "HGD_JOBS": "1",
           "PYTHONPATH": str(repo)}  # the copy's hgd and pipeline, in every stage DVC runs
    run = subprocess.run([sys.executable, *args], cwd=repo, capture_output=True, text=True, env=env)
    assert run.returncode == 0, (args, run.stdout[-2000:], run.stderr[-4000:])
    return run


def _has_colour(png: Path, rgb: tuple[int, int, int]) -> bool:
    from matplotlib.image import imread

    pixels = (imread(png)[..., :3] * 255).round().astype(int)
    return bool((np.abs(pixels - np.array(rgb)).max(axis=-1) <= 8).any())


@pytest.mark.slow(seconds=400)
def test_a_sixth_method_runs_through_the_job_the_study_and_the_report(tmp_path):
    repo = repo_copy(tmp_path / "repo")
    registry = repo / "hgd/algorithms/methods.py"
    before = {p: p.read_bytes() for p in repo.rglob("*") if p.is_file() and ".git" not in p.parts}
    # the four files: the gate module, the registry entry (with its Need), the conf file, (this test)
    (repo / "hgd/algorithms/doubt_gate.py").write_text(GATE)
    registry.write_text(registry.read_text() + ENTRY)
    (repo / "conf/method/doubtgate.yaml").write_text("name: doubtgate\n")
    touched = {p for p in repo.rglob("*") if p.is_file() and ".git" not in p.parts and before.get(p) != p.read_bytes()}
    assert touched == {repo / "hgd/algorithms/doubt_gate.py", registry, repo / "conf/method/doubtgate.yaml"}

    # the smoke DVC job over four methods, one seed: the new method's stages read D (its Need) and run
    methods = f"protocol.methods=[{','.join(METHODS)}]"
    _run(repo, "-m", "pipeline.params", "protocol=smoke", "eval=smoke", "protocol.seeds=[1]", methods,
         "tracking.enabled=false")
    dag = yaml.safe_load((repo / "pipeline/dags/doubtgate/dvc.yaml").read_text())["stages"]
    assert "outputs/seed/datasets" in dag["rollout-doubtgate-1"]["deps"]  # D_BC: what N_1 was trained on
    _run(repo, "-m", "dvc", "repro", "--quiet")
    results = json.loads((repo / "outputs/report/results.json").read_text())
    assert set(results["methods"]) == set(METHODS)
    rollout = json.loads((repo / "outputs/metrics/rollout-doubtgate-1.json").read_text())
    assert rollout  # its rollout stage ran and wrote its metrics
    report = (repo / "outputs/report/report.md").read_text()
    assert "DoubtGate" in report
    assert _has_colour(repo / "outputs/report/learning_curves.png", (0x94, 0x00, 0xD3))  # its own colour

    # a one-condition smoke study of the four methods
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({"seeds": [1], "methods": METHODS, "design": "full", "factors": {},
                                    "base": ["protocol=smoke", "eval=smoke", "protocol.seeds=[1]"],
                                    "extra": [{"name": "only", "overrides": []}]}))
    _run(repo, "-m", "pipeline.study", f"spec={spec}", f"out={tmp_path / 'study'}", "jobs=1")
    study = json.loads((tmp_path / "study/study.json").read_text())
    (condition,) = study["conditions"]
    assert set(condition["methods"]) == set(METHODS)
    assert _has_colour(tmp_path / "study/study.png", (0x94, 0x00, 0xD3))
