"""Where the pipeline's artifacts live: one folder per stage output, a file per training seed inside."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path


@dataclass(frozen=True)
class Layout:
    """The artifact tree under one root (outputs/ for DVC, a job folder for a sweep).

    Every stage output is one folder holding one file per training seed (seed_<s>.npz, ...),
    so a DVC stage that runs every seed has one output and each seed's artifacts stay
    apart. A Layout with `seed` set names that seed's files; `for_seed(s)` gives it.
    """

    root: Path
    seed: int | None = None

    def for_seed(self, seed: int) -> Layout:
        return replace(self, seed=int(seed))

    def _own(self, folder: Path, suffix: str = "") -> Path:
        if self.seed is None:
            raise ValueError("this Layout names no training seed: use layout.for_seed(s)")
        return folder / f"seed_{self.seed}{suffix}"

    # -- one folder per stage output, every seed's file inside ---------------------------
    def datasets_dir(self, method: str | None, epoch: int) -> Path:
        """D after `epoch` epochs of `method` (epoch 0: D_BC, shared by every method)."""
        return self.root / "seed" / "datasets" if epoch == 0 else self.epoch_dir(method, epoch) / "datasets"

    def novices_dir(self, method: str | None, epoch: int) -> Path:
        """N_{epoch+1}, trained on datasets_dir(method, epoch) (epoch 0: N_1, shared)."""
        return self.root / "seed" / "novices" if epoch == 0 else self.epoch_dir(method, epoch) / "novices"

    @property
    def permitted_dir(self) -> Path:
        """P's limits fitted to the expert's driving on D_BC (shared by every method)."""
        return self.root / "seed" / "permitted"

    def rollouts_dir(self, method: str, epoch: int) -> Path:
        return self.epoch_dir(method, epoch) / "rollouts"

    def critics_dir(self, method: str, epoch: int) -> Path:
        """ThriftyDAgger's risk critic for epoch `epoch` and the novice-only episodes it was trained on."""
        return self.epoch_dir(method, epoch) / "critic"

    def method_dir(self, method: str) -> Path:
        return self.root / method

    def epoch_dir(self, method: str | None, epoch: int) -> Path:
        return self.method_dir(str(method)) / f"epoch_{epoch}"

    @property
    def threshold_dir(self) -> Path:
        # outside outputs/hgdagger/, which the stage reads as one directory
        return self.root / "threshold"

    def evaluation_dir(self, method: str) -> Path:
        return self.root / "eval" / method

    # risk and compare live beside eval/, which holds only the methods' folders: compare and the
    # report read eval/ as one directory (DVC cannot list a folder per configured method)
    @property
    def risk_root(self) -> Path:
        return self.root / "risk"

    @property
    def compare_root(self) -> Path:
        return self.root / "compare"

    def fallback_dir(self, method: str) -> Path:
        return self.root / "fallback" / method

    # -- one seed's files ------------------------------------------------------------------
    def dataset(self, method: str | None, epoch: int) -> Path:
        return self._own(self.datasets_dir(method, epoch), ".npz")

    def novice(self, method: str | None, epoch: int) -> Path:
        return self._own(self.novices_dir(method, epoch), ".safetensors")

    def fit_report(self, method: str | None, epoch: int) -> Path:
        """How N_{epoch+1}'s fit went (fit.json beside it: epochs run, whether it stopped before the cap)."""
        return self._own(self.novices_dir(method, epoch), ".fit.json")

    def permitted(self) -> Path:
        return self._own(self.permitted_dir, ".json")

    def rollout(self, method: str, epoch: int) -> Path:
        return self._own(self.rollouts_dir(method, epoch), ".npz")

    def critic(self, method: str, epoch: int) -> Path:
        """This seed's critic checkpoint (critic.npz) for epoch `epoch` of `method`."""
        return self._own(self.critics_dir(method, epoch)) / "critic.npz"

    def critic_episodes(self, method: str, epoch: int) -> Path:
        """The novice-only episodes (Records) that epoch's critic added to its training data."""
        return self._own(self.critics_dir(method, epoch)) / "episodes.npz"

    def threshold(self) -> Path:
        return self._own(self.threshold_dir, ".json")

    def evaluation(self, method: str) -> Path:
        """This seed's folder of `method`'s evaluation (curve.json, final.json, drives.npz)."""
        return self._own(self.evaluation_dir(method))

    def fallback(self, method: str) -> Path:
        """This seed's fallback evaluation of `method`'s final novice (fallback.json)."""
        return self._own(self.fallback_dir(method)) / "fallback.json"

    @property
    def risk_dir(self) -> Path:
        return self._own(self.risk_root)

    @property
    def compare(self) -> Path:
        return self._own(self.compare_root) / "compare.json"

    @property
    def reference_steering(self) -> Path:
        """The references' per-start steering histograms on the test starts (steering.json)."""
        return self._own(self.compare_root) / "steering.json"

    @property
    def expert_drives(self) -> Path:
        return self._own(self.compare_root) / "expert_drives.npz"

    # -- across seeds --------------------------------------------------------------------
    @property
    def report_dir(self) -> Path:
        return self.root / "report"

    def metrics(self, stage: str) -> Path:
        """A stage's metrics, every seed's (DVC metrics: identical runs give identical files)."""
        return self.root / "metrics" / f"{stage}.json"

    def timings(self, stage: str) -> Path:
        """A stage's wall times (not a DVC output: they differ on every run)."""
        return self.root / "timings" / f"{stage}.json"

    @property
    def tracking_record(self) -> Path:
        """The track stage's record of the MLflow run it logged (not in git: every clone logs its own)."""
        return self.root / "tracking" / "run.json"
