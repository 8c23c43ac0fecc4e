"""The condition study: its design, its checks before any work, its outputs, resuming."""

from __future__ import annotations

import json

import pytest
import yaml

from hgd.errors import ConfigError
from pipeline import study


def spec(tmp_path, **changes):
    doc = {"seeds": [1], "base": ["protocol=smoke", "eval=smoke", "protocol.seeds=[1]"],
           "factors": {"eval_starts": {"nominal": ["eval.starts=nominal"], "random": ["eval.starts=random"]}},
           "design": "full", **changes}
    path = tmp_path / "spec.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def test_a_half_design_keeps_the_conditions_of_even_parity():
    factors = {f: {"lo": [f"{f}=0"], "hi": [f"{f}=1"]} for f in "abc"}
    full = study.conditions({"factors": factors, "design": "full"})
    half = study.conditions({"factors": factors, "design": "half"})
    assert len(full) == 8 and len(half) == 4
    # the last factor's level is the parity of the others': lo-lo-lo, lo-hi-hi, hi-lo-hi, hi-hi-lo
    assert [c["name"] for c in half] == ["lo-lo-lo", "lo-hi-hi", "hi-lo-hi", "hi-hi-lo"]
    assert half[1]["overrides"] == ["a=0", "b=1", "c=1"]


@pytest.mark.parametrize(("changes", "message"), [
    ({"factors": {}, "extra": []}, "no condition"),
    ({"factors": {"x": {"only": []}}}, "exactly two levels"),
    ({"design": "third"}, "design"),
    ({"extra": [{"overrides": []}]}, "needs a name"),
    ({"seeds": []}, "seeds"),
])
def test_a_bad_spec_is_refused_before_any_work(tmp_path, capsys, changes, message):
    with pytest.raises(SystemExit) as exit_:
        study.main([f"spec={spec(tmp_path, **changes)}", f"out={tmp_path / 'out'}"])
    assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_condition_that_does_not_compose_is_named_before_any_work(tmp_path, capsys):
    bad = spec(tmp_path, extra=[{"name": "typo", "overrides": ["eval.startz=random"]}])
    with pytest.raises(SystemExit):
        study.main([f"spec={bad}", f"out={tmp_path / 'out'}"])
    assert "study condition 'typo'" in capsys.readouterr().err and not (tmp_path / "out").exists()
    with pytest.raises(SystemExit):
        study.main([f"spec={spec(tmp_path)}", "only=nope", f"out={tmp_path / 'out'}"])
    assert "unknown study condition(s) nope" in capsys.readouterr().err


@pytest.mark.slow
def test_a_two_condition_study_writes_its_files_and_resumes_without_recomputing(tmp_path, monkeypatch):
    out = tmp_path / "out"
    result = study.main([f"spec={spec(tmp_path)}", f"out={out}", "jobs=1"])
    assert [c["name"] for c in result["conditions"]] == ["nominal", "random"]
    saved = json.loads((out / "study.json").read_text())
    for c in saved["conditions"]:
        assert set(c) >= {"name", "overrides", "methods", "claims"}
        assert set(c["methods"]) == {"bc", "dagger", "hgdagger"}
        assert set(c["methods"]["hgdagger"]["final"]["collision_rate"]) >= {"mean", "ci", "per_seed"}
        assert set(c["claims"]) == {"R1", "R2", "R3", "R4", "final"}
    assert "| nominal |" in (out / "study.md").read_text() and (out / "study.png").exists()

    def must_not_run(*args, **kwargs):
        raise AssertionError("a finished condition was recomputed")

    monkeypatch.setattr(study, "run_stages", must_not_run)
    again = study.main([f"spec={spec(tmp_path)}", f"out={out}", "jobs=1"])
    assert again["conditions"] == result["conditions"]
