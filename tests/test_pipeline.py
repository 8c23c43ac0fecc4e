"""The pipeline: config composition and validation, stages on tiny data, atomic writes,
DVC end to end, Hydra multirun with MLflow, an unreachable tracking store."""

from __future__ import annotations

import ast
import json
import os
import re
import shutil
import sqlite3
import subprocess
import sys
import warnings
from pathlib import Path

import pytest
import yaml

from conftest import repo_copy
from hgd.algorithms.methods import ALL_METHODS
from hgd.errors import ConfigError, DataError
from hgd.experts.human import HumanConfig
from pipeline.base import config as C
from pipeline.base.atomic import write_bytes
from pipeline.runner import StageContext, check_dag, seed_config
from pipeline.sweeps.job import run_job
from pipeline.base.layout import Layout
from pipeline.params import dvc_text, params_document, write_params
from pipeline.base.readers import MissingArtifact, read_json
from pipeline.dag import dag_stages, dvc_files
from pipeline.stages import job_stages, readme_table
from pipeline.track import track
from pipeline.tracking.tracker import Tracker

ROOT = Path(__file__).resolve().parent.parent
SMOKE = ["protocol=smoke", "eval=smoke", "tracking.enabled=false"]
# HGD_JOBS=1: a stage runs its seeds one after another (xdist already puts a test on each core)
ENV = {**os.environ, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}", "PYTHONUNBUFFERED": "1",
       "HGD_JOBS": "1"}


def options(group: str) -> list[str]:
    return sorted(p.stem for p in (C.CONF_DIR / group).glob("*.yaml"))


# -- configuration -------------------------------------------------------------------
@pytest.mark.parametrize("group", ["env", "expert", "novice", "method", "schedule", "protocol", "eval", "tracking"])
def test_every_option_of_every_group_composes_and_validates(group):
    assert options("method") == sorted(ALL_METHODS)  # one file per registry entry
    assert {"paper", "smoke"} <= set(options("protocol")) and {"paper", "smoke"} <= set(options("eval"))
    for option in options(group):
        cfg = C.compose([f"{group}={option}"])
        if group == "method":
            assert cfg.method.name == option
        if group == "schedule":
            assert C.method_setup(cfg).schedule(1) == pytest.approx({"constant": 0.5}.get(option, 0.85))


@pytest.mark.parametrize("choice", [["expert=ideal"], ["expert.preset=ideal"]])
def test_the_ideal_preset_is_chosen_by_group_or_by_key(choice):
    cfg = C.compose(choice)
    ideal = C.expert_setup(cfg).human
    assert cfg.expert.preset == "ideal" and ideal == C.preset_human("ideal")
    # ideal.yaml is a delta on human.yaml: every imperfection off, authority_window inherited
    assert ideal == HumanConfig(reaction_delay=0.0, steering_noise=0.0, wheel_time_constant=0.0, overcorrection=0.0,
                                authority_window=1.0, lane_change_spread=0.0)
    assert "authority_window" not in (C.CONF_DIR / "expert" / "ideal.yaml").read_text()
    human = C.expert_setup(C.compose(["expert.preset=human"])).human
    assert human.reaction_delay == 0.2 and human.overcorrection == 1.0


def test_hgd_defaults_are_the_human_preset_and_unknown_presets_are_refused():
    assert C.preset_human("human") == HumanConfig()  # the library's defaults: the paper-faithful person
    for person in ("expert=keyboard", "expert=joystick"):  # a person's config keeps them for its simulated twin
        assert C.expert_setup(C.compose([person])).human == HumanConfig()
    with pytest.raises(ConfigError, match=r"unknown expert preset 'robot' \(known: human, ideal; conf/expert/\)"):
        C.compose(["expert.preset=robot"])
    with pytest.raises(ConfigError, match="unknown expert preset 'keyboard'"):
        C.preset_human("keyboard")  # a real person, not a simulated one


def test_smoke_configs_state_only_what_differs():
    cfg, paper = C.compose(["protocol=smoke", "eval=smoke"]), C.compose()
    assert list(cfg.protocol.seeds) == [1, 2] and cfg.protocol.epochs == 2
    assert cfg.eval.layout_seed == paper.eval.layout_seed  # inherited from paper.yaml, not copied
    assert "layout_seed" not in (C.CONF_DIR / "eval" / "smoke.yaml").read_text()


@pytest.mark.parametrize(
    ("override", "named"),
    [
        ("+env.lane_widht=3", "lane_widht"),
        ("env.lane_width=wide", "env.lane_width"),
        ("env.lane_width=-1", "lane_width"),
        ("methods.dagger.schedule.initial=1.5", "methods.dagger.schedule.initial"),
        ("methods.dagger.schedule.decay=fast", "'methods.dagger.schedule.decay'"),
        ("+expert.human.patience=1", "'expert.human.patience'"),
        ("expert.gate.ttc=soon", "'expert.gate.ttc'"),
        ("+expert.preset.name=x", "'expert.preset'"),
        ("+method.schedule=linear", "'method.schedule'"),
        ("protocol.labels_per_epoch=-5", "protocol.labels_per_epoch"),
        ("novice.members=0", "members"),
        ("+protocol.epoch=3", "epoch"),
        ("protocol.seeds=[]", "protocol.seeds"),
        ("protocol.seeds=[1,2,1]", "protocol.seeds lists 1"),
        ("protocol.seeds=[-3]", "protocol.seeds"),
    ],
)
def test_bad_config_stops_at_start_naming_the_key(override, named):
    with pytest.raises(ConfigError, match=named.replace(".", r"\.")):
        C.compose([override])


def test_keys_hgd_gives_no_default_must_be_set_and_a_persons_keys_are_typed():
    cfg = C.flatten(C.compose())
    partial = {}
    for key, value in cfg.items():
        if key not in ("method.name", "methods.dagger.schedule.kind"):
            section, _, rest = key.partition(".")
            node = partial.setdefault(section, {})
            *parents, leaf = rest.split(".")
            for p in parents:
                node = node.setdefault(p, {})
            node[leaf] = value
    with pytest.raises(ConfigError, match=r"config key\(s\) method\.name, methods\.dagger\.schedule\.kind must be set"):
        C.validate(partial)
    with pytest.raises(ConfigError, match="'expert.input.dead_band'"):
        C.compose(["expert=keyboard", "expert.input.dead_band=wide"])
    with pytest.raises(ConfigError, match="'expert.input'"):
        C.compose(["+expert.input.dead_band=0.1"])  # the simulated expert has no device


def test_unknown_method_is_refused():
    with pytest.raises(ConfigError, match="method/ddagger"):
        C.compose(["method=ddagger"])
    with pytest.raises(ConfigError, match="protocol"):
        C.compose(["protocol=nope"])
    with pytest.raises(ConfigError, match="unknown method 'ddagger'"):
        C.validate(_with(C.compose(), "method.name", "ddagger"))


def _with(cfg, key, value):
    from omegaconf import OmegaConf

    cfg = OmegaConf.to_container(cfg)
    section, field = key.split(".")
    cfg[section][field] = value
    return OmegaConf.create(cfg)


def test_committed_params_yaml_and_dvc_yaml_are_the_composition_of_conf_and_the_stage_table():
    committed = yaml.safe_load((ROOT / "params.yaml").read_text())
    cfg = C.compose()
    assert committed == params_document(cfg)
    texts = dvc_text(cfg)  # every DVC file: the root dvc.yaml and each method's, and no other method's
    assert sorted(texts) == sorted(_dvc_files(ROOT)), "a method's DVC file is missing or left: run python -m pipeline.params"
    for rel, text in texts.items():
        assert (ROOT / rel).read_text() == text, f"{rel} is stale: run python -m pipeline.params"
    assert committed["methods"]["dagger"]["schedule"]["kind"] == "exponential"
    assert "schedule" not in committed and "schedule" not in committed["methods"]["bc"]
    assert "chain" not in committed, "params.yaml holds parameters, not the DAG's plumbing"
    # each robot-gated method's settings live under its name, only the keys its gate reads
    assert "robot" not in committed
    assert committed["methods"]["ensembledagger"]["robot"] == {"alpha": 0.01, "tau_doubt": None, "tau_discrepancy": None,
                                                           "tail_rows": 50}
    assert {"alpha", "agreement_tolerance", "critic_steps", "novice_episodes"} <= set(committed["methods"]["thriftydagger"]["robot"])
    assert "tau_doubt" not in committed["methods"]["thriftydagger"]["robot"]


def test_dvc_plots_draw_one_colour_per_method_from_the_local_template():
    """dvc.yaml's plots name .dvc/plots/by_method.json; DVC's renderer fills it (hand-made points of two
    methods' curve files) into a spec that colours by the method, taken from the file's name."""
    from dvc_render import VegaRenderer

    plots = dvc_files(("bc", "hgdagger"), 2)[Path("dvc.yaml")]["plots"]
    points = [{"labels": 300, "collision_rate": 0.2, "rev": "workspace", "filename": "BC.json"},
              {"labels": 300, "collision_rate": 0.1, "rev": "workspace", "filename": "HG-DAgger.json"}]
    for plot in plots:
        (title, body), = plot.items()
        assert list(body["y"]) == ["outputs/report/curves/BC.json", "outputs/report/curves/HG-DAgger.json"]
        spec = VegaRenderer(points, title, template=body["template"], template_dir=str(ROOT / ".dvc" / "plots"),
                            x="labels", y="collision_rate", title=title).get_filled_template()
        assert spec["encoding"]["color"]["field"] == "method" and spec["encoding"]["strokeDash"]["field"] == "rev"
        assert spec["transform"] == [{"calculate": "replace(datum.filename, '.json', '')", "as": "method"}]
        assert spec["data"]["values"] == points and spec["encoding"]["y"]["field"] == "collision_rate"
    assert "/dvc_plots/" in (ROOT / ".gitignore").read_text().splitlines()


def test_the_dag_wires_each_epoch_to_the_one_before_and_names_stages_by_id():
    stages = dag_stages(("bc", "dagger", "hgdagger", "thriftydagger"), 2)
    # epoch 2's rollout reads N_2, epoch 1's the shared N_1 (the DVC end-to-end test runs one epoch); epoch 2's
    # aggregate extends epoch 1's D; BC's rollouts read no novice (the expert drives)
    assert stages["rollout-dagger-2"]["deps"][-1] == "outputs/dagger/epoch_1/novices"
    assert stages["rollout-dagger-1"]["deps"][-1] == "outputs/seed/novices"
    assert not any("novices" in d or "datasets" in d for d in stages["rollout-bc-2"]["deps"])
    assert stages["aggregate-dagger-2"]["deps"][-2:] == ["outputs/dagger/epoch_1/datasets", "outputs/dagger/epoch_2/rollouts"]
    # the human gate's P is fitted to the expert on D_BC (stage permitted), which every rollout and the risk maps read
    assert stages["permitted"]["deps"][-1] == "outputs/seed/datasets"
    assert stages["permitted"]["outs"][0] == "outputs/seed/permitted"
    assert all("outputs/seed/permitted" in stages[s]["deps"] for s in ("rollout-hgdagger-1", "rollout-dagger-2", "risk"))
    assert stages["aggregate-dagger-2"]["outs"][0] == "outputs/dagger/epoch_2/datasets"
    # ThriftyDAgger's gate reads the method's earlier rollouts, N_1 with D_BC and its epoch's critic: deps
    # of its rollouts; its critic stage (only ThriftyDAgger has one) reads N_i, D_BC and the earlier epochs'
    deps = stages["rollout-thriftydagger-2"]["deps"]
    assert {"outputs/thriftydagger/epoch_1/rollouts", "outputs/seed/novices", "outputs/seed/datasets",
            "outputs/thriftydagger/epoch_2/critic"} <= set(deps)
    assert "outputs/dagger/epoch_1/rollouts" not in stages["rollout-dagger-2"]["deps"]
    assert stages["critic-thriftydagger-2"]["deps"][-4:] == [
        "outputs/thriftydagger/epoch_1/novices", "outputs/seed/datasets", "outputs/thriftydagger/epoch_1/rollouts",
        "outputs/thriftydagger/epoch_1/critic"]
    assert stages["critic-thriftydagger-1"]["outs"][0] == "outputs/thriftydagger/epoch_1/critic"
    assert not any(sid.startswith("critic-") and "thrifty" not in sid for sid in stages)
    # each stage's name is its id: its command's stage, method and epoch, and its metrics file
    assert stages["train-0"]["cmd"] == "python -m pipeline.train epoch=0"
    assert stages["train-bc-2"]["outs"][-1] == {"outputs/metrics/train-bc-2.json": {"cache": False}}
    # `dvc metrics show` shows the headline alone: a stage's per-seed figures are plain outs
    assert [sid for sid, body in stages.items() if "metrics" in body] == ["report"]
    assert stages["report"]["metrics"] == [{"outputs/metrics/report.json": {"cache": False}}]
    assert stages["evaluate-hgdagger"]["cmd"] == "python -m pipeline.evaluate method=hgdagger"
    assert "methods.dagger" in stages["rollout-dagger-1"]["params"]
    # the order a job runs them in: epoch i of a method is its rollout, aggregate and train
    ids = [sid for sid, _, _ in job_stages(("dagger",), 2)]
    assert ids == ["seed", "permitted", "train-0", "rollout-dagger-1", "aggregate-dagger-1", "train-dagger-1",
                   "rollout-dagger-2", "aggregate-dagger-2", "train-dagger-2", "evaluate-dagger", "compare", "report"]
    assert "threshold" in [sid for sid, _, _ in job_stages(("hgdagger",), 1)]
    assert [sid for sid, _, _ in job_stages(("thriftydagger",), 1)][3:7] == [
        "critic-thriftydagger-1", "rollout-thriftydagger-1", "aggregate-thriftydagger-1", "train-thriftydagger-1"]


def test_the_readme_stage_table_is_the_stage_tables():
    assert readme_table() in (ROOT / "README.md").read_text(), "README's stage table is stale: python -m pipeline.stages"


def test_params_compose_the_methods_a_run_compares(tmp_path):
    doc = params_document(C.compose([*SMOKE, "protocol.methods=[bc,dagger,hgdagger]"]))
    assert list(doc["methods"]) == ["bc", "dagger", "hgdagger"] and "robot" not in doc
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(params_document(C.compose([*SMOKE, "methods.thriftydagger.robot.alpha=0.05",
                                                              "protocol.methods=[bc,dagger,hgdagger,thriftydagger]"]))))
    assert C.method_setup(C.load_params(path), "thriftydagger").robot.alpha == 0.05
    with pytest.raises(ConfigError, match="protocol.methods .* lacks hgdagger"):
        params_document(C.compose([*SMOKE, "protocol.methods=[bc,dagger]"]))
    with pytest.raises(ConfigError, match="protocol.methods: unknown method 'dager'"):
        C.compose([*SMOKE, "protocol.methods=[bc,dager,hgdagger]"])


def test_regenerating_dvc_yaml_drops_the_lock_entries_of_stages_it_no_longer_has(tmp_path):
    # DVC rewrites the whole lock after every stage and never drops an entry itself
    live = "  seed:\n    cmd: python -m pipeline.seed\n    deps:\n    - path: hgd\n      md5: ab.dir\n"
    stale = "  rollout-bc-3:\n    cmd: python -m pipeline.rollout method=bc epoch=3\n    outs:\n    - path: x\n"
    quoted = "  'train@bc-1':\n    cmd: old\n"
    lock = tmp_path / "dvc.lock"
    lock.write_text("schema: '2.0'\nstages:\n" + stale + live + quoted)
    # each method's lock is pruned to its own file's stages: an epoch fewer, a stage of another file
    own = "  rollout-bc-1:\n    cmd: python -m pipeline.rollout method=bc epoch=1\n"
    bc_lock = tmp_path / "pipeline" / "dags" / "bc" / "dvc.lock"
    bc_lock.parent.mkdir(parents=True)
    bc_lock.write_text("schema: '2.0'\nstages:\n" + stale + own + live)
    gone = tmp_path / "pipeline" / "dags" / "faircoin"  # a method no longer configured: its files go
    gone.mkdir()
    for name in ("dvc.yaml", "dvc.lock"):
        (gone / name).write_text("stages: {}\n")
    write_params(SMOKE, tmp_path / "params.yaml")  # two epochs: rollout-bc-3 is gone
    assert lock.read_text() == "schema: '2.0'\nstages:\n" + live  # the live entry byte for byte
    assert bc_lock.read_text() == "schema: '2.0'\nstages:\n" + own
    assert not gone.exists()
    assert sorted(_dvc_files(tmp_path)) == [Path("dvc.yaml"), *(Path(f"pipeline/dags/{m}/dvc.yaml") for m in
                                                               ("bc", "dagger", "hgdagger"))]
    write_params(SMOKE, tmp_path / "params.yaml")
    assert lock.read_text() == "schema: '2.0'\nstages:\n" + live
    (tmp_path / "elsewhere").mkdir()
    write_params(SMOKE, tmp_path / "elsewhere" / "params.yaml")  # no lock: none is made
    assert not list((tmp_path / "elsewhere").rglob("dvc.lock"))
    for rel in _dvc_files(ROOT):  # every committed lock holds its own file's stages, no other
        if (ROOT / rel).with_name("dvc.lock").exists():
            committed = yaml.safe_load((ROOT / rel).with_name("dvc.lock").read_text())["stages"]
            assert set(committed) == set(yaml.safe_load((ROOT / rel).read_text())["stages"]), rel


def test_each_method_has_its_own_dvc_file_and_a_stage_added_to_the_table_lands_in_it(monkeypatch):
    from pipeline import stages as S

    methods = ("bc", "dagger", "hgdagger", "thriftydagger")
    files = dvc_files(methods, 2)
    assert list(files) == [Path("dvc.yaml"), *(Path(f"pipeline/dags/{m}/dvc.yaml") for m in methods)]
    assert list(files[Path("dvc.yaml")]["stages"]) == ["seed", "permitted", "train-0", "threshold", "risk", "compare",
                                                      "report", "track"]
    assert "plots" in files[Path("dvc.yaml")] and "plots" not in files[Path("pipeline/dags/bc/dvc.yaml")]
    assert list(files[Path("pipeline/dags/bc/dvc.yaml")]["stages"]) == [
        "rollout-bc-1", "aggregate-bc-1", "train-bc-1", "rollout-bc-2", "aggregate-bc-2", "train-bc-2", "evaluate-bc",
        "fallback-bc"]
    # a method's stages run in the repository root: their paths are as the root file's
    body = files[Path("pipeline/dags/dagger/dvc.yaml")]["stages"]["rollout-dagger-2"]
    assert body["wdir"] == "../../.." and {k: v for k, v in body.items() if k != "wdir"} == dag_stages(methods, 2)[
        "rollout-dagger-2"]
    # stages added to the table (named by existing modules: a stage's name is its module's)
    extra = S.Stage("headline", "a per-method stage added to the table", over=S.Over.METHOD,
                    reads=lambda lay, it: [lay.evaluation_dir(it.method)], writes=lambda lay, it: [lay.root / "audit" / it.method])
    once = S.Stage("verify", "a shared stage added to the table", reads=lambda lay, it: [lay.report_dir],
                   writes=lambda lay, it: [lay.root / "summary"])
    monkeypatch.setattr(S, "TABLE", (*S.TABLE, extra, once))
    files = dvc_files(methods, 2)
    for m in methods:
        assert files[Path(f"pipeline/dags/{m}/dvc.yaml")]["stages"][f"headline-{m}"]["outs"][0] == f"outputs/audit/{m}"
    root = files[Path("dvc.yaml")]["stages"]
    assert "verify" in root and not any(s.startswith("headline") for s in root)
    assert S.made_by("evaluation", "dagger").endswith("under DVC: dvc repro pipeline/dags/dagger/dvc.yaml:evaluate-dagger)")


def test_every_method_stage_feeds_the_root_files_so_dvc_repro_from_the_root_runs_it():
    """`dvc repro` with no target reproduces the root dvc.yaml's stages and whatever they depend on: every
    stage of a method's file must reach the report through the outs it writes."""
    stages = dag_stages(ALL_METHODS, 2)
    writer = {}
    for name, body in stages.items():
        for out in body["outs"]:
            writer[out if isinstance(out, str) else next(iter(out))] = name
    reached, todo = set(), list(dvc_files(ALL_METHODS, 2)[Path("dvc.yaml")]["stages"])
    while todo:
        name = todo.pop()
        if name not in reached:
            reached.add(name)
            todo += [writer[d] for d in stages[name]["deps"] if d in writer]
    assert reached == set(stages)


def _dvc_files(root: Path) -> list[Path]:
    """The DVC files of a checkout, relative to it: the root dvc.yaml and each method's."""
    return [Path("dvc.yaml"), *(p.relative_to(root) for p in sorted((root / "pipeline" / "dags").glob("*/dvc.yaml")))]


def test_a_stage_depends_on_its_module_the_modules_it_imports_pipeline_base_as_one_folder_and_hgd():
    from pipeline.dag import code_deps

    # rollout imports pipeline.person and the stage runner, and through pipeline/runner.py the stage table; the
    # package's __init__ runs before any stage where it holds code
    init = ["pipeline/__init__.py"] if (ROOT / "pipeline" / "__init__.py").stat().st_size else []
    assert code_deps("pipeline.rollout") == ["pipeline/rollout.py", *init, "pipeline/base", "pipeline/person.py",
                                             "pipeline/runner.py", "pipeline/stages.py", "hgd"]
    assert code_deps("pipeline.aggregate") == ["pipeline/aggregate.py", *init, "pipeline/base", "pipeline/runner.py",
                                               "pipeline/stages.py", "hgd"]


def test_load_params_reads_overrides_and_refuses_typos(tmp_path):
    path = tmp_path / "params.yaml"
    write_params(SMOKE, path)
    assert C.load_params(path, ["protocol.labels_per_epoch=7"]).protocol.labels_per_epoch == 7
    with pytest.raises(ConfigError, match="sede"):
        C.load_params(path, ["sede=7"])
    with pytest.raises(ConfigError, match="not found"):
        C.load_params(tmp_path / "missing.yaml")
    # a structure dvc.yaml does not hold is refused before a stage runs
    check_dag(C.load_params(path), tmp_path / "dvc.yaml")
    with pytest.raises(ConfigError, match="stale"):
        check_dag(C.load_params(path, ["protocol.epochs=3"]), tmp_path / "dvc.yaml")


# -- stages on tiny data ---------------------------------------------------------------
@pytest.fixture(scope="module")
def smoke_job(tmp_path_factory):
    """Every stage of HG-DAgger on the smoke protocol, in process."""
    root = tmp_path_factory.mktemp("job")
    cfg = C.compose([*SMOKE, "method=hgdagger"])
    results = run_job(cfg, root, show_progress=False)
    return cfg, root, results


def test_stages_write_every_artifact_of_every_seed_apart(smoke_job):
    cfg, root, results = smoke_job
    assert list(cfg.protocol.seeds) == [1, 2]
    for seed in (1, 2):
        layout = Layout(root).for_seed(seed)
        for path in (layout.dataset(None, 0), layout.novice(None, 0), layout.rollout("hgdagger", 2),
                     layout.dataset("hgdagger", 2), layout.novice("hgdagger", 2), layout.threshold(),
                     layout.risk_dir / "safety.json", layout.compare):
            assert path.exists() and f"seed_{seed}" in str(path), path
        s = f"seed_{seed}"
        assert results["seed"][s]["labels"] == cfg.protocol.seed_labels
        assert results["aggregate-hgdagger-2"][s]["labels"] == cfg.protocol.seed_labels + sum(
            results[f"rollout-hgdagger-{i}"][s]["labels"] for i in (1, 2))
    one, two = (Layout(root).for_seed(s).dataset(None, 0).read_bytes() for s in (1, 2))
    assert one != two, "each seed has its own expert data"
    assert (root / "report" / "report.md").exists()
    assert not list(root.rglob("*.tmp")), "no temporary files left behind"


def test_results_json_has_the_documented_schema(smoke_job):
    cfg, root, _ = smoke_job
    results = json.loads((root / "report" / "results.json").read_text())
    assert results["seeds"] == [1, 2]
    final = results["methods"]["hgdagger"]["final"]
    for key in ("collision_rate", "departure_rate", "stall_rate", "metres", "progress", "bhattacharyya", "lane_line_share"):
        entry = final[key]
        assert set(entry) >= {"mean", "ci", "per_seed"} and len(entry["per_seed"]) == 2, key
        assert entry["ci"] is None or (entry["ci"][0] <= entry["mean"] <= entry["ci"][1] and entry["ci"][0] >= 0), key
    # the test starts per seed (eval.final.starts: the smoke preset's 4, the Bhattacharyya distances' too), and
    # beside the interval over seeds the one over seeds and starts
    for key, entry in final.items():
        assert entry["starts"] == cfg.eval.final.starts, key
    for key in ("collision_rate", "departure_rate", "stall_rate", "metres", "progress", "collisions", "lane_line_share",
                "bhattacharyya", "bhattacharyya_ideal"):
        lo, hi = final[key]["ci_starts"]
        assert 0 <= lo <= hi, key
    assert "relative difference" in results["equivalence"]["rule"] and set(results["equivalence"]["relative"]) >= {
        "collision_rate", "bhattacharyya"}
    # the world (issue 23): the expert's D_BC steps outside the P fitted to it, per seed; P's limits; S's numbers
    world = results["world"]
    assert set(world["expert_outside_p"]) >= {"mean", "ci", "per_seed"} and len(world["expert_outside_p"]["per_seed"]) == 2
    assert world["expert_outside_p"]["mean"] <= 1e-3
    assert world["permitted"]["max_heading"]["per_seed"] == [0.40, 0.40]  # the paper's world, the human preset
    assert world["start_set"]["y_range"] == 3.0 - 0.75
    assert set(results["intervals"]) >= {"ci", "ci_starts"}
    # the paper's 5,000-sample drive, its own paper-comparable row
    paper = results["methods"]["hgdagger"]["paper_drive"]
    for key in ("collision_rate", "departure_rate", "metres", "progress", "samples", "bhattacharyya"):
        assert set(paper[key]) >= {"mean", "ci", "per_seed", "starts"} and paper[key]["starts"] == cfg.eval.final.layouts
    assert paper["bhattacharyya"]["per_seed"] != final["bhattacharyya"]["per_seed"]  # another drive, another distance
    # how the fits went (issue 33): per seed, the share of the method's fits N_1..N_{K+1} that stopped before the
    # cap, and their mean epochs, read back from each novice's fit.json
    training = results["methods"]["hgdagger"]["training"]
    fit = json.loads(Layout(root).for_seed(1).fit_report(None, 0).read_text())
    assert set(fit) >= {"epochs_run", "max_epochs", "stopped_early", "best_epoch", "val_mse"}
    for key in ("fits_stopped_early", "epochs_run"):
        assert set(training[key]) >= {"mean", "ci", "per_seed"} and len(training[key]["per_seed"]) == 2, key
    assert 0 <= training["fits_stopped_early"]["mean"] <= 1 and training["epochs_run"]["mean"] >= 1
    assert all(s <= cfg.eval.final.samples for s in paper["samples"]["per_seed"])
    seed_final = json.loads((Layout(root).for_seed(1).evaluation("hgdagger") / "final.json").read_text())
    assert len(seed_final["per_start"]["metres"]) == cfg.eval.final.starts
    assert len(results["methods"]["hgdagger"]["learning_curves"]) == 2
    assert results["methods"]["hgdagger"]["learning_curves"][0][-1]["layouts"] == cfg.eval.curve_starts
    assert len(results["methods"]["hgdagger"]["learning_curve"]) == 3  # N_1 .. N_3
    for claim in ("R1", "R2", "R3", "R4", "final"):
        assert results["claims"][claim]["holds"] in (True, False, None)
    report = (root / "report" / "report.md").read_text()
    assert report.startswith("# HG-DAgger reproduction report")
    for heading in ("Table II", "Figs. 3 and 4", "Table I", "The permitted set P", "lane-line share", "|y| ≤ 2.25 m"):
        assert heading in report
    assert (root / "report" / "learning_curves.png").exists()


def test_the_report_captions_every_figure_and_names_methods_as_the_registry_does(smoke_job):
    import re

    from hgd.algorithms.methods import display_name

    _, root, _ = smoke_job
    text = (root / "report" / "report.md").read_text()
    lines = text.splitlines()
    images = [i for i, line in enumerate(lines) if line.startswith("![")]
    assert len(images) >= 4  # learning curves, test drives, safety, risk maps, ...
    numbers = []
    for i in images:  # the image, a blank line, its caption "*Figure N. ...*"
        caption = re.fullmatch(r"\*Figure (\d+)\. .{20,}\*", lines[i + 2])
        assert lines[i + 1] == "" and caption, lines[i:i + 3]
        numbers.append(int(caption.group(1)))
        assert (root / "report" / re.search(r"\]\(([^)]+)\)", lines[i]).group(1)).is_file()
    assert numbers == list(range(1, len(images) + 1))
    # every method row of every table is named by the method registry; no other spelling anywhere
    names = {display_name(m) for m in ALL_METHODS} | {"simulated human (reference)", "ideal expert (reference)"}
    firsts = [cells[0] for block in re.findall(r"(?:^\|.*\|$\n?)+", text, flags=re.M)
              for row in block.strip().splitlines()[2:] if (cells := [c.strip() for c in row.strip("|").split("|")])
              and block.startswith(("| method |", "| paper (vehicle) |"))]
    assert firsts and set(firsts) <= names, set(firsts) - names
    assert "HG-DAgger" in firsts
    assert not [m for m in ALL_METHODS if f"| {m} |" in text]  # no registry key where a name belongs
    for other in ("behavioral cloning", "behavioural cloning", "hg-dagger"):  # other spellings, any case
        assert not [w for w in re.findall(other, text, flags=re.I) if w not in names], other


def test_same_config_and_seed_give_the_same_datasets_and_metrics(smoke_job, tmp_path):
    cfg, root, _ = smoke_job
    run_job(cfg, tmp_path, show_progress=False)
    for sid in ("seed", "rollout-hgdagger-1", "aggregate-hgdagger-2", "threshold", "evaluate-hgdagger", "risk"):
        # (the files, not the dicts: NaN != NaN)
        assert (root / "metrics" / f"{sid}.json").read_bytes() == (tmp_path / "metrics" / f"{sid}.json").read_bytes()
    layout, other = Layout(root).for_seed(2), Layout(tmp_path).for_seed(2)
    for path in (layout.dataset("hgdagger", 2), layout.novice("hgdagger", 2)):
        assert path.read_bytes() == other.root.joinpath(path.relative_to(root)).read_bytes()
    assert json.loads((root / "report" / "results.json").read_text())["methods"] == \
        json.loads((tmp_path / "report" / "results.json").read_text())["methods"]


def _ctx(root: Path, overrides=()) -> StageContext:
    cfg = C.compose([*SMOKE, *overrides])
    return StageContext(seed_config(cfg, 1), Layout(root).for_seed(1), show_progress=False)


def test_a_stage_without_its_upstream_artifact_says_which_stage_to_run(tmp_path):
    from pipeline import aggregate, rollout, threshold, train

    with pytest.raises(MissingArtifact, match="run the train"):
        rollout.run(_ctx(tmp_path), method="dagger", epoch=1)
    with pytest.raises(MissingArtifact, match="run the seed"):
        train.run(_ctx(tmp_path), epoch=0)
    with pytest.raises(MissingArtifact, match="run the seed"):
        aggregate.run(_ctx(tmp_path), method="bc", epoch=1)
    with pytest.raises(MissingArtifact, match="run the rollout"):
        threshold.run(_ctx(tmp_path))
    # where it runs under DVC: a method's stage by its file's address
    with pytest.raises(MissingArtifact, match=r"dvc repro pipeline/dags/dagger/dvc.yaml:train-dagger-1\)"):
        rollout.run(_ctx(tmp_path), method="dagger", epoch=2)


def test_the_stage_that_makes_a_file_is_worded_only_for_a_message(tmp_path, monkeypatch):
    """A reader takes the maker's name as a function (pipeline.stages.made_by plans the DAG): a file that is
    there and sound never calls it; a missing one and a broken one call it for their message."""
    asked = []

    def maker() -> str:
        asked.append(1)
        return "evaluate-dagger"

    sound, broken = tmp_path / "sound.json", tmp_path / "broken.json"
    sound.write_text('{"n": 3}')
    broken.write_text('{"n": ')
    assert read_json(sound, maker, types={"n": int}) == {"n": 3} and asked == []
    with pytest.raises(MissingArtifact, match=r"gone.json is missing: run the evaluate-dagger stage first"):
        read_json(tmp_path / "gone.json", maker)
    with pytest.raises(DataError, match=r"broken.json: not valid JSON .*; rerun the evaluate-dagger stage"):
        read_json(broken, maker)
    assert asked == [1, 1]
    # a stage's own reads (StageContext) plan nothing where the file is there
    from pipeline import runner
    from pipeline.base.atomic import write_json

    monkeypatch.setattr(runner, "made_by", lambda *kind: asked.append(kind) or "threshold")
    ctx = _ctx(tmp_path)
    write_json(ctx.layout.threshold(), {"tau": 0.5})
    assert ctx.tau() == 0.5 and asked == [1, 1]
    with pytest.raises(MissingArtifact, match="run the threshold stage first"):
        ctx.rollout("hgdagger", 1)
    assert asked == [1, 1, ("rollouts", "hgdagger", 1)]


def test_every_error_exit_is_its_line_and_its_status(capsys):
    from pipeline.base.errors import fail

    for error, status in ((ConfigError("protocol.epochs must be >= 1"), 2), ("study stopped: OSError: full", 1)):
        with pytest.raises(SystemExit) as exit_:
            fail(error, status)
        assert exit_.value.code == status and exit_.value.__suppress_context__
    assert capsys.readouterr().err == "error: protocol.epochs must be >= 1\nerror: study stopped: OSError: full\n"
    with pytest.raises(SystemExit) as exit_:
        fail(DataError("x.json: lacks tau"))  # bad input by default
    assert exit_.value.code == 2


def test_pipeline_base_imports_nothing_above_it():
    """pipeline/base is the floor every stage stands on: its modules import hgd and each other, no other
    pipeline module (the stage table, the runner, the packages by job)."""
    for path in sorted((ROOT / "pipeline" / "base").glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text())):
            names = ([node.module or ""] if isinstance(node, ast.ImportFrom)
                     else [a.name for a in node.names] if isinstance(node, ast.Import) else [])
            above = [n for n in names if n.split(".")[0] == "pipeline" and not n.startswith("pipeline.base")]
            assert not above, f"{path.relative_to(ROOT)} imports {above}"


def test_truncated_or_foreign_json_and_npz_artifacts_are_refused_by_name(smoke_job, tmp_path):
    from pipeline import risk

    _, root, _ = smoke_job
    layout = Layout(tmp_path).for_seed(1)
    shutil.copytree(root / "seed", tmp_path / "seed")
    shutil.copytree(root / "hgdagger", tmp_path / "hgdagger")
    for broken in (b'{"tau": 0.1', b'{"taux": 0.1}'):
        write_bytes(layout.threshold(), broken)
        with pytest.raises(DataError, match="seed_1.json"):
            risk.run(_ctx(tmp_path))
    from pipeline.base.readers import read_records

    data = (Layout(root).for_seed(1).evaluation("hgdagger") / "drives.npz").read_bytes()
    write_bytes(tmp_path / "drives.npz", data[: len(data) // 2])
    with pytest.raises(DataError, match="drives.npz"):
        read_records(tmp_path / "drives.npz", "evaluate")


def test_artifacts_get_the_usual_file_mode(tmp_path):
    path = tmp_path / "a.json"
    write_bytes(path, b"{}")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask


def test_a_truncated_or_corrupted_dataset_is_refused_not_half_read(smoke_job, tmp_path):
    from pipeline import train

    _, root, _ = smoke_job
    data = Layout(root).for_seed(1).dataset(None, 0).read_bytes()
    target = Layout(tmp_path).for_seed(1).dataset(None, 0)
    for broken in (data[: len(data) // 2], data[:-10], data[:5000] + bytes([data[5000] ^ 0xFF]) + data[5001:]):
        write_bytes(target, broken)
        with pytest.raises(DataError, match="datasets/seed_1.npz"):
            train.run(_ctx(tmp_path), epoch=0)


def test_an_interrupted_write_leaves_the_previous_artifact(tmp_path, monkeypatch):
    path = tmp_path / "a" / "artifact.bin"
    write_bytes(path, b"previous result")

    def killed(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", killed)
    with pytest.raises(KeyboardInterrupt):
        write_bytes(path, b"new result")
    assert path.read_bytes() == b"previous result"
    assert [p.name for p in path.parent.iterdir()] == ["artifact.bin"]


def test_an_unreachable_tracking_store_warns_once_and_the_pipeline_completes(smoke_job):
    cfg, root, _ = smoke_job
    tracker = Tracker("http://127.0.0.1:9", "hgd", enabled=True)  # nothing listens on port 9
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = track(cfg, Layout(root), tracker, name="job", tags={})
    unavailable = [w for w in caught if "unavailable" in str(w.message)]
    assert len(unavailable) == 1 and not tracker.enabled and run is None


def test_tracking_logs_a_parent_run_and_one_run_per_method_and_seed_with_overlay_keys(smoke_job, tmp_path):
    cfg, root, _ = smoke_job
    db = tmp_path / "mlflow.db"
    parent = track(cfg, Layout(root), Tracker(f"sqlite:///{db}", "hgd"), name="dvc repro", tags={"pipeline": "dvc"})
    with sqlite3.connect(db) as con:
        status = dict(con.execute("select run_uuid, status from runs"))
        children = [r for r, p in con.execute("select run_uuid, value from tags where key = 'mlflow.parentRunId'")
                    if p == parent]
        tags = dict(con.execute("select key, value from tags where run_uuid = ?", (parent,)))
        steps = [s for (s,) in con.execute("select step from metrics where key = 'curve/collision_rate_by_labels'")]
        keys = {k for (k,) in con.execute("select distinct key from metrics")}
        kind = con.execute("select value from experiment_tags where key = 'mlflow.experimentKind'").fetchone()
    assert len(children) == 2 and set(status.values()) == {"FINISHED"}  # hgdagger x seeds 1, 2
    assert {"git_commit", "config_sha256"} <= set(tags)
    assert 300 in steps, "learning curves are logged with step = expert labels"
    # the expert's burden and the test-time fallback, per method and seed
    assert {"training/labels", "training/context_switches_per_km", "fallback/expert/collision_rate",
            "fallback/brake/progress", "final/progress"} <= keys
    assert kind == ("custom_model_development",)


def test_every_stage_depends_on_the_code_it_imports():
    """A code change reruns every stage whose output it can change: each stage's deps in dvc.yaml
    cover the hgd and pipeline files its command's module imports when it loads (each checked in
    a fresh interpreter; an import inside a function is not seen here)."""
    stages = {name: body for f in _dvc_files(ROOT) for name, body in yaml.safe_load((ROOT / f).read_text())["stages"].items()}
    probe = ("import importlib, sys; importlib.import_module(sys.argv[1])\n"
             "print('\\n'.join(m.__file__ for m in list(sys.modules.values()) if getattr(m, '__file__', None)))")
    checked = set()
    for name, stage in stages.items():
        body = stage.get("do", stage)
        module = body["cmd"].split()[2]
        if module in checked:
            continue
        checked.add(module)
        out = subprocess.run([sys.executable, "-c", probe, module], cwd=ROOT,
                             env=ENV, capture_output=True, text=True, check=True).stdout
        files = [Path(f).resolve() for f in out.split()]
        imported = {f.relative_to(ROOT).as_posix() for f in files if f.stat().st_size  # pipeline/__init__.py is empty
                    and (f.is_relative_to(ROOT / "hgd") or f.is_relative_to(ROOT / "pipeline"))}
        deps = [d for d in body["deps"] if not d.startswith(("outputs", "$"))]
        uncovered = sorted(f for f in imported if not any(f == d or f.startswith(d.rstrip("/") + "/") for d in deps))
        assert not uncovered, f"stage {name} ({module}) imports files its deps leave out: {uncovered}"


# -- command lines -----------------------------------------------------------------------
def test_stage_command_line_reports_bad_input_clearly():
    run = subprocess.run([sys.executable, "-m", "pipeline.rollout", "method=bc"], cwd=ROOT, env=ENV,
                         capture_output=True, text=True)
    assert run.returncode == 2 and "needs epoch=..." in run.stderr
    run = subprocess.run([sys.executable, "-m", "pipeline.params", "protocol=smoke", "methods.dagger.schedule.decay=2"], cwd=ROOT,
                         env=ENV, capture_output=True, text=True)
    assert run.returncode == 2 and "methods.dagger.schedule.decay" in run.stderr
    for args, named in ((["method=bc", "epoch=x"], "epoch must be"), (["method=bc", "epoch=0"], "epochs start at 1"),
                        (["method=bc", "epoch=9"], "outside the protocol"),
                        (["method=bc", "epoch=1", "protocol.seeds=[]"], "protocol.seeds")):
        run = subprocess.run([sys.executable, "-m", "pipeline.rollout", *args], cwd=ROOT, env=ENV,
                             capture_output=True, text=True)
        assert run.returncode == 2 and named in run.stderr and "Traceback" not in run.stderr, run.stderr


@pytest.mark.parametrize(("args", "named"), [
    (["env.lane_width=3", "env.lane_width=4"], "env.lane_width is given more than once"),
    (["protocol=smoke", "protocol=paper"], "protocol is given more than once"),
    (["methods.dagger.schedule=3"], re.escape("methods.dagger.schedule is a section of settings (e.g. methods.dagger.schedule.kind")),
    (["eval.safety=3"], re.escape("eval.safety is a section of settings (e.g. eval.safety.samples=...), not a value: got eval.safety=3")),
    (["methods=3"], re.escape("methods is a section of settings (e.g. methods.bc.name=...), not a value")),
    (["expert=keyboard", "expert.session=3"], re.escape("expert.session is a section of settings (e.g. expert.session.")),
])
def test_params_refuses_a_setting_given_twice_as_a_stage_does(tmp_path, args, named):
    from pipeline.params import write_params

    with pytest.raises(ConfigError, match=named):
        write_params(args, tmp_path / "params.yaml")
    assert not list(tmp_path.iterdir())  # refused before anything is written


@pytest.mark.parametrize(("args", "named"), [
    (["epoch=abc"], "epoch must be a whole number >= 0"),
    (["epoch=-1"], "epoch must be a whole number >= 0"),
    (["epoch=1", "method=thriftydagger", "novice=n.safetensors"], "novice= with method=thriftydagger: its critic stage"),
    (["epoch=1", "method=bcc"], "unknown method 'bcc'"),
    (["epoch=2"], "needs method=bc|dagger|hgdagger"),
])
def test_a_persons_epoch_with_bad_arguments_is_refused_by_name(capsys, args, named):
    from pipeline.collect import main

    with pytest.raises(SystemExit) as exit_:
        main(["expert=keyboard", *args], show_progress=False)
    assert exit_.value.code == 2 and named in capsys.readouterr().err


def _dvc(repo: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "dvc", *args], cwd=repo, env=ENV, capture_output=True, text=True)


def _ran(run: subprocess.CompletedProcess) -> set[str]:
    """The ids of the stages a `dvc repro` ran (DVC names a method file's stage by its address: FILE:ID)."""
    return {line.split("'")[1].rpartition(":")[2] for line in run.stdout.splitlines() if line.startswith("Running stage")}


@pytest.mark.slow(seconds=160)
def test_the_smoke_protocol_reproduces_the_shipped_reference(tmp_path):
    """tests/data/smoke_md5.json: every output of `python -m pipeline.params protocol=smoke eval=smoke && dvc repro`
    (but the report's and tracking's, which carry the commit; results.json without its provenance), made by the code of
    the commit that ships it, here and on every machine the tests run on (pipeline.base.cpu's pins). After a code
    change that changes results, regenerate it: `python -m pipeline.verify --write-reference tests/data/smoke_md5.json`
    after that smoke run."""
    repo = repo_copy(tmp_path)
    subprocess.run([sys.executable, "-m", "pipeline.params", "protocol=smoke", "eval=smoke"], cwd=repo, env=ENV,
                   check=True, capture_output=True)
    run = _dvc(repo, "repro")
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    check = subprocess.run([sys.executable, "-m", "pipeline.verify", "--reference", str(ROOT / "tests" / "data" / "smoke_md5.json")],
                           cwd=repo, env=ENV, capture_output=True, text=True)
    lines = check.stdout.splitlines()
    first = next((line.strip() for line in lines[lines.index("differing:") + 1:]), "") if "differing:" in lines else ""
    assert check.returncode == 0, f"first output that differs (stage: output): {first}\n{check.stdout[-2000:]}{check.stderr}"
    # the study's condition `main` (the main job's own configuration) gives the main job's per-seed figures
    spec = tmp_path / "spec.yaml"
    spec.write_text(yaml.safe_dump({"seeds": [2], "methods": ["bc", "dagger", "hgdagger"], "factors": {}, "design": "full",
                                    "base": ["protocol=smoke", "eval=smoke"], "extra": [{"name": "main", "overrides": []}]}))
    run = subprocess.run([sys.executable, "-m", "pipeline.study", f"spec={spec}", f"out={tmp_path / 'study'}", "jobs=1",
                          f"tracking.uri=sqlite:///{tmp_path / 'mlflow.db'}"], cwd=repo, env=ENV, capture_output=True,
                         text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    from pipeline.reporting.study import overlap

    main = json.loads((repo / "outputs" / "report" / "results.json").read_text())
    lines = overlap(json.loads((tmp_path / "study" / "study.json").read_text()), main)
    assert "identical in every figure" in lines[0] and not any("differs" in line for line in lines), "\n".join(lines)


@pytest.mark.slow(seconds=150)  # the suite's longest test: it starts first (tests/conftest.py)
def test_dvc_repro_runs_the_smoke_protocol_and_reruns_only_what_changed(tmp_path):
    repo = repo_copy(tmp_path)
    # four of the five methods (EnsembleDAgger's stages are the same functions; its run through the
    # stages is test_a_robot_gated_method_runs_through_the_pipeline_with_its_burden): a shorter DAG
    # and one epoch: 27 stages (the per-epoch stages of the smoke protocol's two epochs are the same commands)
    subprocess.run([sys.executable, "-m", "pipeline.params", *SMOKE, "protocol.methods=[bc,dagger,hgdagger,thriftydagger]",
                    "protocol.epochs=1"], cwd=repo, env=ENV, check=True, capture_output=True)

    first = _dvc(repo, "repro")
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    for name in ("report/report.md", "report/results.json", "threshold/seed_2.json", "risk/seed_1/safety.json",
                 "metrics/report.json", "fallback/thriftydagger/seed_2/fallback.json", "eval/thriftydagger/seed_1/training.json"):
        assert (repo / "outputs" / name).exists(), name
    assert "\r" not in first.stdout + first.stderr, "no progress-bar redraws in a log"
    assert not list((repo / "outputs").rglob("*.tmp"))

    second = _dvc(repo, "repro")
    assert second.returncode == 0 and "Running stage" not in second.stdout
    # every DVC file's stages ran (`dvc repro` from the root), each method's recorded in its own lock
    assert (repo / "pipeline" / "dags" / "thriftydagger" / "dvc.lock").exists()
    assert "rollout-bc-1" not in (repo / "dvc.lock").read_text()

    # one method's outputs gone: its stages rerun, and those downstream of them would (--force-downstream:
    # where the outputs came out otherwise); the same outputs again, so the report is not rerun
    bc = {"rollout-bc-1", "aggregate-bc-1", "train-bc-1", "evaluate-bc", "fallback-bc"}
    report = (repo / "outputs" / "report" / "results.json").read_bytes()
    for gone in ("bc", "eval/bc", "fallback/bc"):
        shutil.rmtree(repo / "outputs" / gone)
    dry = _dvc(repo, "repro", "--dry", "--force-downstream")
    assert dry.returncode == 0 and _ran(dry) == bc | {"compare", "report", "track"}, dry.stdout[-3000:]
    again = _dvc(repo, "repro")
    assert again.returncode == 0 and _ran(again) == bc, again.stdout[-3000:] + again.stderr[-3000:]
    assert (repo / "outputs" / "report" / "results.json").read_bytes() == report

    # a setting reruns the stages that read it and those after them, and nothing else: DAgger's
    # schedule and a robot-gated method's keys live under the method. Each edit alone is checked
    # with a dry run (--force-downstream: what a real change of the outputs would reach), then
    # both together with one real run.
    def reached(edit) -> set[str]:
        edited = yaml.safe_load((repo / "params.yaml").read_text())
        edit(edited)
        (repo / "params.yaml").write_text(yaml.safe_dump(edited, sort_keys=False))
        dry = _dvc(repo, "repro", "--dry", "--force-downstream")
        assert dry.returncode == 0, dry.stderr[-3000:]
        (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
        return _ran(dry)

    def schedule(p: dict) -> None:
        p["methods"]["dagger"]["schedule"]["initial"] = 0.5  # beta_1: epoch 1 changes

    def robot(p: dict) -> None:
        p["methods"]["thriftydagger"]["robot"]["alpha"] = 0.05

    params = yaml.safe_load((repo / "params.yaml").read_text())
    after = {"compare", "report", "track"}
    for edit, m in ((schedule, "dagger"), (robot, "thriftydagger")):
        critic = {f"critic-{m}-1"} if m == "thriftydagger" else set()  # alpha: the critic's stage reads it too
        expected = {f"{s}-{m}-1" for s in ("rollout", "aggregate", "train")} | {f"evaluate-{m}", f"fallback-{m}"} | critic
        assert reached(edit) == expected | after, m
    schedule(params)
    robot(params)
    (repo / "params.yaml").write_text(yaml.safe_dump(params, sort_keys=False))
    third = _dvc(repo, "repro")
    assert third.returncode == 0, third.stderr[-3000:]
    ran = _ran(third)
    assert ran == {f"{s}-{m}" for s in ("rollout", "aggregate", "train") for m in ("dagger-1", "thriftydagger-1")} | {
        f"{s}-{m}" for s in ("evaluate", "fallback") for m in ("dagger", "thriftydagger")} | after | {
        "critic-thriftydagger-1"}, ran
    metrics = {p.name: p.read_bytes() for p in (repo / "outputs" / "metrics").glob("*-bc-*.json")}
    assert metrics and all(b"wall_time" not in v for v in metrics.values()), "timings live apart from metrics"


@pytest.mark.slow(seconds=120)
def test_the_main_command_fills_mlflow_in_a_fresh_clone_and_a_rerun_leaves_it(tmp_path):
    """The store is git-ignored, so a fresh clone lacks it while its dvc.lock matches the code: the
    track stage's own out (outputs/tracking/run.json, git-ignored as well) is then missing and dvc
    repro runs track alone; a second repro runs nothing and leaves the store as it was."""
    repo = repo_copy(tmp_path)
    subprocess.run([sys.executable, "-m", "pipeline.params", "protocol=smoke", "eval=smoke", "protocol.epochs=1",
                    "protocol.methods=[bc,dagger,hgdagger]"], cwd=repo, env=ENV, check=True, capture_output=True)
    first = _dvc(repo, "repro")
    assert first.returncode == 0, first.stdout[-3000:] + first.stderr[-3000:]
    db = repo / "outputs" / "mlflow.db"

    def runs() -> tuple[list[str], dict[str, list[str]]]:
        with sqlite3.connect(db) as con:
            names = dict(con.execute("select run_uuid, name from runs"))
            status = set(dict(con.execute("select run_uuid, status from runs")).values())
            parents = dict(con.execute("select run_uuid, value from tags where key = 'mlflow.parentRunId'"))
        assert status == {"FINISHED"}
        top = [r for r in names if r not in parents]
        return top, {p: sorted(names[r] for r, q in parents.items() if q == p) for p in top}

    top, children = runs()
    assert len(top) == 1 and len(children[top[0]]) == 6  # 3 methods x the smoke protocol's 2 seeds
    for name in ("mlflow.db", "tracking/run.json"):  # what a fresh clone of the repository lacks
        (repo / "outputs" / name).unlink()
    fresh = _dvc(repo, "repro")
    assert fresh.returncode == 0, fresh.stdout[-3000:] + fresh.stderr[-3000:]
    ran = _ran(fresh)
    assert ran == {"track"}, ran
    top, children = runs()
    assert len(top) == 1 and len(children[top[0]]) == 6
    before = db.read_bytes()
    again = _dvc(repo, "repro")
    assert again.returncode == 0 and "Running stage" not in again.stdout
    assert db.read_bytes() == before


@pytest.mark.slow
def test_two_parallel_sweep_jobs_lose_no_run_and_no_metric(tmp_path):
    db = tmp_path / "mlflow.db"
    run = subprocess.run(
        [sys.executable, "-m", "pipeline.sweep", "-m", "method=bc,dagger", "protocol=smoke", "eval=smoke",
         f"tracking.uri=sqlite:///{db}", f"hydra.sweep.dir={tmp_path / 'sweep'}"],
        cwd=ROOT, env=ENV, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "Sweep summary" in run.stdout and "| method=bc |" in run.stdout and "| method=dagger |" in run.stdout
    summary = json.loads((tmp_path / "sweep" / "summary.json").read_text())
    assert set(summary["final"]) == {"method=bc", "method=dagger"}
    assert len(summary["learning_curves"]["method=bc"]) == 3  # N_1 .. N_3 of the smoke protocol
    assert (tmp_path / "sweep" / "learning_curves.png").exists()
    jobs = sorted((tmp_path / "sweep").glob("*/job_result.json"))
    assert [json.loads(p.read_text())["method"] for p in jobs] == ["bc", "dagger"]
    with sqlite3.connect(db) as con:
        runs = dict(con.execute("select run_uuid, name from runs"))
        status = dict(con.execute("select run_uuid, status from runs"))
        parents = dict(con.execute("select run_uuid, value from tags where key = 'mlflow.parentRunId'"))
    sweep_runs = [r for r, name in runs.items() if name.startswith("sweep")]
    job_runs = [r for r in runs if parents.get(r) in sweep_runs]
    seed_runs = [r for r in runs if parents.get(r) in job_runs]
    assert len(sweep_runs) == 1 and len(job_runs) == 2 and len(seed_runs) == 4  # 2 jobs x 2 seeds
    assert set(status.values()) == {"FINISHED"}


@pytest.mark.slow
@pytest.mark.parametrize("method", ["ensembledagger", "thriftydagger"])
def test_a_robot_gated_method_runs_through_the_pipeline_with_its_burden(tmp_path, method):
    cfg = C.compose([*SMOKE, f"method={method}", "protocol.seeds=[1]"])
    results = run_job(cfg, tmp_path, show_progress=False)
    rollout = results[f"rollout-{method}-1"]["seed_1"]
    assert {"expert_share", "context_switches_per_km", "mean_intervention_s", "interventions"} <= set(rollout)
    if method == "ensembledagger":  # Menda et al.: the expert labels every visited state, the gate decides who acts
        assert rollout["labels"] == rollout["steps"] > rollout["expert_steps"]
    else:  # ThriftyDAgger: only the expert's steps are labelled
        assert rollout["labels"] == rollout["expert_steps"]
    report = json.loads((tmp_path / "report" / "results.json").read_text())
    assert set(report["methods"]) == {method}
    training = report["methods"][method]["training"]
    assert "context_switches_per_km" in training
    # the contract: takeovers by each cause of the method's gate, and the labels' error against the ideal expert
    causes = {"ensembledagger": {"doubt", "discrepancy"}, "thriftydagger": {"novelty", "risk"}}[method]
    assert set(training["takeovers_by_cause"]) == causes
    for summary in (*training["takeovers_by_cause"].values(), training["label_error_rad"]):
        assert {"mean", "ci", "per_seed"} <= set(summary) and len(summary["per_seed"]) == 1
    assert sum(training["takeovers_by_cause"][c]["mean"] for c in causes) >= rollout["takeovers"]
    assert {f"takeovers_{c}" for c in causes} <= set(rollout)
    if method == "thriftydagger":  # its critic stage ran before each epoch's rollout
        assert (tmp_path / "thriftydagger" / "epoch_2" / "critic" / "seed_1" / "critic.npz").exists()
        assert results["critic-thriftydagger-1"]["seed_1"]["steps"] > 0


@pytest.mark.slow(seconds=60)
def test_a_method_added_to_the_registry_runs_through_a_smoke_job(tmp_path):
    """Adding a method is its registry entry plus its conf/method file: in a scratch copy of the
    repository, a new method (a fair coin picks who drives) gets its DVC stages from the stage table
    and runs through every stage of a smoke job, report included."""
    repo = repo_copy(tmp_path)
    methods = repo / "hgd" / "algorithms" / "methods.py"
    text = methods.read_text()
    entry = ('REGISTRY["faircoin"] = Method("faircoin", "Fair coin", lambda c: CoinFlipGate(0.5), False, 99, '
             '"a fair coin picks who drives; every step is labelled", Style("grey", "D"))\n\n')
    methods.write_text(text.replace("PAPER_METHODS: tuple[str, ...] =", entry + "PAPER_METHODS: tuple[str, ...] =", 1))
    (repo / "conf" / "method" / "faircoin.yaml").write_text("# a fair coin picks who drives\nname: faircoin\n")
    run = subprocess.run([sys.executable, "-m", "pipeline.params", *SMOKE, "protocol.epochs=1",
                          "protocol.methods=[bc,dagger,hgdagger,faircoin]"], cwd=repo, env=ENV, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    stages = yaml.safe_load((repo / "pipeline" / "dags" / "faircoin" / "dvc.yaml").read_text())["stages"]
    assert {"rollout-faircoin-1", "aggregate-faircoin-1", "train-faircoin-1", "evaluate-faircoin", "fallback-faircoin"} <= set(stages)
    job = ("from pipeline.base import config as C; from pipeline.sweeps.job import run_job; from pathlib import Path; "
           "cfg = C.compose(['protocol=smoke', 'eval=smoke', 'tracking.enabled=false', 'protocol.epochs=1', "
           "'method=faircoin']); run_job(cfg, Path('job'), show_progress=False)")
    run = subprocess.run([sys.executable, "-c", job], cwd=repo, env=ENV, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr[-3000:]
    results = json.loads((repo / "job" / "report" / "results.json").read_text())
    assert list(results["methods"]) == ["faircoin"] and results["methods"]["faircoin"]["final"]["collision_rate"]
    rollout = json.loads((repo / "job" / "metrics" / "rollout-faircoin-1.json").read_text())
    assert 0 < rollout["seed_1"]["expert_share"] < 1  # the coin let both drive


def test_the_reports_first_screen_says_who_wins_on_what(smoke_job):
    """The first 40 lines hold the claims' table (paper | measured | verdict), the best-method sentence
    and the learning curves; each claim's long wording comes once, below; the decision rule once. A
    job of one method has no verdicts: its first screen says why, once."""
    from hgd.evaluation.config import paper_results
    from pipeline.reporting.summary import first_screen

    diff = {"diff": {"mean": -0.002, "ci": [-0.003, -0.001], "n": 5}}
    claims = {k: {"statement": f"claim {k}", "sentence": f"measured {k}", "verdict": v, "holds": v == "holds",
                  "numbers": {rate: {"hgdagger-dagger": diff, "hgdagger-bc": diff}
                              for rate in ("collision_rate", "departure_rate")}}
              for k, v in zip(("R1", "R2", "R3", "R4", "final"), ("holds", "fails", "equivalent", "undecided", "holds"))}
    methods = {m: {"final": {"collision_rate": {"mean": rate, "starts": 100}}}
               for m, rate in (("bc", 0.004), ("dagger", 0.002), ("hgdagger", 0.001))}
    screen = "\n".join(first_screen({"seeds": [1, 2, 3], "claims": claims, "methods": methods}, paper_results(),
                                     "learning_curves.png"))
    assert screen.splitlines()[0] == "| claim | what the paper reported | what we measured (mean [95 % interval over seeds]) | verdict |"
    assert "| **R1** | HG-DAgger's learning curves at or below DAgger's and BC's (Figs. 3–4) | collisions /m HG-DAgger " \
           "− DAgger -2.0e-03 [-3.0e-03, -1.0e-03], − BC -2.0e-03 [-3.0e-03, -1.0e-03]; departures /m − DAgger " \
           "-2.0e-03 [-3.0e-03, -1.0e-03], − BC -2.0e-03 [-3.0e-03, -1.0e-03] | **holds** |" in screen
    assert "| **R3** |" in screen and "**equivalent** |" in screen and "**undecided** |" in screen
    assert "collisions /m: HG-DAgger (1.0e-03) (next DAgger, 2.0e-03)" in screen and "learning_curves.png" in screen
    cfg, root, _ = smoke_job
    text = (root / "report" / "report.md").read_text()
    first = "\n".join(text.splitlines()[:40])
    assert "**No verdicts:**" in first and "learning_curves.png" in first
    sentences = {c["sentence"] for c in json.loads((root / "report" / "results.json").read_text())["claims"].values()}
    assert all(text.count(sentence) == 1 for sentence in sentences)


def test_the_best_method_sentence_names_the_lowest_mean_and_the_runner_up():
    from pipeline.reporting.summary import best_sentence

    results = {"seeds": [1, 2], "methods": {
        "bc": {"final": {"collision_rate": {"mean": 0.004, "starts": 100}, "departure_rate": {"mean": 0.0}}},
        "dagger": {"final": {"collision_rate": {"mean": 0.002}, "departure_rate": {"mean": 0.001}}},
        "hgdagger": {"final": {"collision_rate": {"mean": 0.001}, "departure_rate": {"mean": 0.0}}}}}
    sentence = best_sentence(results)
    assert "100 test starts per seed, mean over 2 seeds" in sentence
    assert "collisions /m: HG-DAgger (1.0e-03) (next DAgger, 2.0e-03)" in sentence
    assert "departures /m: BC and HG-DAgger (0) (next DAgger, 1.0e-03)" in sentence
    assert "Bhattacharyya" not in sentence  # no method has it: no claim made
