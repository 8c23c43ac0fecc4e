"""MLflow tracking that never stops the pipeline.

The store is `tracking.uri` (default sqlite:///outputs/mlflow.db). If it cannot be
reached, the first failure prints one warning, tracking switches off for the rest of
the process, and the metrics remain in DVC's metric files. A command that must not start
without its store (the condition study) calls `require()` first, which refuses it by name.
"""

from __future__ import annotations

import os
import sys
import time
import warnings
from collections.abc import Iterable, Mapping
from pathlib import Path
from typing import Any

from hgd.errors import ConfigError

PARAM_VALUE_LIMIT = 6000  # MLflow caps a param value at 6,000 characters
BATCH_PARAMS, BATCH_METRICS = 100, 1000  # MLflow's log_batch limits
SEARCH_PAGE = 1000  # runs per page of a search
RETRIES = 5  # SQLite under parallel writers may report "database is locked" briefly


class Tracker:
    def __init__(self, uri: str, experiment: str, enabled: bool = True) -> None:
        self.uri = uri
        self.experiment = experiment
        self.enabled = enabled
        self._client = None
        self._experiment_id: str | None = None
        self._warned = False

    # -- connection ---------------------------------------------------------------------
    def _connect(self):
        if self._client is None:
            if self.uri.startswith("http"):
                # fail fast instead of MLflow's minutes of retries against a dead server
                os.environ.setdefault("MLFLOW_HTTP_REQUEST_MAX_RETRIES", "0")
                os.environ.setdefault("MLFLOW_HTTP_REQUEST_TIMEOUT", "5")
            if self.uri.startswith("sqlite:///"):
                Path(self.uri.removeprefix("sqlite:///")).parent.mkdir(parents=True, exist_ok=True)
            from mlflow.tracking import MlflowClient

            client = MlflowClient(tracking_uri=self.uri)
            found = client.get_experiment_by_name(self.experiment)
            if found is None:
                location = None
                if self.uri.startswith("sqlite:///"):
                    location = (Path(self.uri.removeprefix("sqlite:///")).resolve().parent / "mlartifacts").as_uri()
                try:
                    # opens in MLflow's model-training view, not its GenAI one
                    self._experiment_id = client.create_experiment(
                        self.experiment, artifact_location=location,
                        tags={"mlflow.experimentKind": "custom_model_development"})
                except Exception:  # another process created it first
                    self._experiment_id = client.get_experiment_by_name(self.experiment).experiment_id
            else:
                self._experiment_id = found.experiment_id
            self._client = client
        return self._client

    def _call(self, what: str, fn, *args, **kwargs) -> Any:
        if not self.enabled:
            return None
        for attempt in range(RETRIES):
            try:
                return fn(self._connect(), *args, **kwargs)
            except Exception as exc:  # noqa: BLE001 - any failure of the store is non-fatal by design
                if "locked" in str(exc).lower() and attempt < RETRIES - 1:
                    time.sleep(0.2 * (attempt + 1))
                    continue
                self.disable(f"{what}: {type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''}")
                return None
        return None

    def disable(self, reason: str) -> None:
        self.enabled = False
        if not self._warned:
            self._warned = True
            warnings.warn(f"MLflow tracking at {self.uri} is unavailable ({reason}); continuing without it, "
                          "metrics stay in the DVC metric files", RuntimeWarning, stacklevel=3)
            print(f"warning: MLflow tracking unavailable ({reason}); metrics stay in DVC metric files", file=sys.stderr)

    def require(self, key: str = "tracking.uri") -> None:
        """Connect now (the store, the experiment): a store that cannot be reached is a ConfigError
        naming `key`, for a command that must not start without it (the study). MLflow's first
        creation of a SQLite store and experiment happens here, in one process, before any worker
        connects (parallel first creations race on SQLite)."""
        if not self.enabled:
            return
        try:
            self._connect()
        except Exception as exc:  # noqa: BLE001 - any failure of the store, named by the setting
            first = str(exc).splitlines()[0] if str(exc) else ""
            raise ConfigError(f"{key} {self.uri}: the MLflow store cannot be reached ({type(exc).__name__}: "
                              f"{first[:300]}); start the server (`mlflow server ...`, see the README) or "
                              "set tracking.enabled=false") from None

    # -- runs ---------------------------------------------------------------------------
    def start_run(self, name: str, tags: Mapping[str, str] | None = None, parent_run_id: str | None = None) -> str | None:
        tags = dict(tags or {})
        if parent_run_id:
            tags["mlflow.parentRunId"] = parent_run_id
        run = self._call("start run", lambda c: c.create_run(self._experiment_id, run_name=name, tags=tags))
        return run.info.run_id if run is not None else None

    def end_run(self, run_id: str | None, status: str = "FINISHED") -> None:
        if run_id:
            self._call("end run", lambda c: c.set_terminated(run_id, status=status))

    def status(self, run_id: str | None) -> str | None:
        """The run's MLflow status (RUNNING, FINISHED, FAILED, KILLED), None where it cannot be read."""
        run = self._call("get run", lambda c: c.get_run(run_id)) if run_id else None
        return run.info.status if run is not None else None

    def reopen(self, run_id: str) -> bool:
        """Mark an existing run of this experiment RUNNING again (a resumed study's parent run); False where
        there is no such live run."""
        run = self._call("get run", lambda c: c.get_run(run_id)) if self.enabled else None
        if run is None or run.info.experiment_id != self._experiment_id or run.info.lifecycle_stage != "active":
            return False
        self._call("reopen run", lambda c: c.update_run(run_id, status="RUNNING"))
        return self.enabled

    def search(self, filter_string: str) -> list:
        """The live runs of this experiment that match an MLflow filter string (every page)."""
        runs: list = []
        token = None
        while self.enabled:
            page = self._call("search runs", lambda c, t=token: c.search_runs(
                [self._experiment_id], filter_string=filter_string, max_results=SEARCH_PAGE, page_token=t))
            if page is None:
                break
            runs += list(page)
            token = page.token
            if not token:
                break
        return runs

    def delete_run(self, run_id: str) -> None:
        """MLflow's delete (the run leaves every view and search; `mlflow gc` removes it for good)."""
        self._call("delete run", lambda c: c.delete_run(run_id))

    def log_params(self, run_id: str | None, params: Mapping[str, Any]) -> None:
        if not run_id:
            return
        from mlflow.entities import Param

        items = [Param(k, str(v)[:PARAM_VALUE_LIMIT]) for k, v in params.items()]
        for i in range(0, len(items), BATCH_PARAMS):
            self._call("log params", lambda c, chunk=items[i:i + BATCH_PARAMS]: c.log_batch(run_id, params=chunk))

    def log_metrics(self, run_id: str | None, metrics: Mapping[str, Any], step: int | None = None) -> None:
        self.log_metric_series(run_id, [(k, v, step) for k, v in metrics.items()])

    def log_metric_series(self, run_id: str | None, points: Iterable[tuple[str, Any, int | None]]) -> None:
        """(key, value, step) triples; non-numeric and non-finite values are skipped."""
        if not run_id:
            return
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = []
        for key, value, step in points:
            if isinstance(value, bool) or not isinstance(value, (int, float)) or value != value or abs(value) == float("inf"):
                continue
            items.append(Metric(_clean_key(key), float(value), now, int(step or 0)))
        for i in range(0, len(items), BATCH_METRICS):
            self._call("log metrics", lambda c, chunk=items[i:i + BATCH_METRICS]: c.log_batch(run_id, metrics=chunk))

    def log_artifact(self, run_id: str | None, path: Path, folder: str | None = None) -> None:
        if run_id and Path(path).exists():
            self._call("log artifact", lambda c: c.log_artifact(run_id, str(path), folder))

    def set_tags(self, run_id: str | None, tags: Mapping[str, str]) -> None:
        if run_id:
            for k, v in tags.items():
                self._call("set tag", lambda c, k=k, v=v: c.set_tag(run_id, k, str(v)[:5000]))

    def log_text(self, run_id: str | None, text: str, name: str) -> None:
        if run_id:
            self._call("log text", lambda c: c.log_text(run_id, text, name))


def _clean_key(key: str) -> str:
    """MLflow keys allow letters, digits, _ - . space / only."""
    return "".join(ch if ch.isalnum() or ch in "_-. /" else "_" for ch in key)
