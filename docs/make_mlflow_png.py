"""Render docs/mlflow_overlay.png and docs/mlflow_collision_rate.png: the README's MLflow recipe, in a real browser.

    pip install playwright            # into any venv; the browser is Debian's (apt-get install chromium)
    python docs/make_mlflow_png.py    # [--chromium /usr/bin/chromium] [--out docs]

A docs tool, not a test (CI needs no browser). It logs the committed outputs
(outputs/report, outputs/metrics) into a fresh SQLite store in a temporary folder with the
`track` stage (`python -m pipeline.track tracking.uri=...`, run by the project's .venv), starts
`mlflow ui` on it, and clicks what the README says: Model training, Group by -> method, the
chart view, then `curve/` in the chart search; one screenshot of the page, one of the
curve/collision_rate_by_labels chart enlarged. Nothing under outputs/ is written.
"""

from __future__ import annotations

import argparse
import shutil
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PORT = 5055


def _python() -> str:
    venv = ROOT / ".venv" / "bin" / "python"
    return str(venv) if venv.exists() else sys.executable


def build_store(folder: Path) -> str:
    uri = f"sqlite:///{folder / 'mlflow.db'}"
    subprocess.run([_python(), "-m", "pipeline.track", f"tracking.uri={uri}"], cwd=ROOT, check=True)
    return uri


def wait_for(url: str, seconds: float = 90.0) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        try:
            with urllib.request.urlopen(url, timeout=2) as r:
                if r.status == 200:
                    return
        except OSError:
            pass
        time.sleep(0.5)
    raise SystemExit(f"error: mlflow ui did not answer at {url} within {seconds:.0f} s")


def experiment_id(uri: str, name: str = "hgd") -> str:
    code = f"from mlflow.tracking import MlflowClient; print(MlflowClient({uri!r}).get_experiment_by_name({name!r}).experiment_id)"
    return subprocess.run([_python(), "-c", code], check=True, capture_output=True, text=True).stdout.strip()


def screenshots(base: str, exp: str, chromium: str, out: Path) -> list[Path]:
    from playwright.sync_api import sync_playwright

    overlay, chart = out / "mlflow_overlay.png", out / "mlflow_collision_rate.png"
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=chromium, args=["--no-sandbox"])
        page = browser.new_page(viewport={"width": 1400, "height": 820})
        # the experiment's runs page, as after clicking "Model training" and the experiment `hgd`
        page.goto(f"{base}/#/experiments/{exp}/runs?workflowType=machine_learning")
        page.get_by_role("button", name="Group by").wait_for(timeout=60_000)
        close = page.locator('button[data-component-id="mlflow.assistant.chat_panel.close"]')
        if close.count():
            close.first.click()
        # click 1 and 2: Group by -> method; click 3: the chart view
        page.get_by_role("button", name="Group by").click()
        page.get_by_text("method", exact=True).first.click()
        page.keyboard.press("Escape")
        page.locator("label:has(input[value=CHART])").click()
        search = page.get_by_placeholder("Search metric charts")
        search.wait_for(timeout=30_000)
        search.fill("curve/")
        page.get_by_text("curve/collision_rate_by_labels", exact=True).first.wait_for(timeout=30_000)
        page.wait_for_timeout(3000)  # the charts draw after their data arrives
        page.screenshot(path=str(overlay))
        # the collision-rate chart enlarged (its full-screen button)
        card = page.locator("[data-testid=experiment-view-compare-runs-card]").filter(
            has_text="curve/collision_rate_by_labels")
        card.first.locator("[data-component-id=fullscreen_button_chartcard]").click()
        page.wait_for_timeout(3000)
        dialog = page.get_by_role("dialog")
        (dialog.first if dialog.count() else page).screenshot(path=str(chart))
        browser.close()
    return [overlay, chart]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    parser.add_argument("--out", type=Path, default=ROOT / "docs")
    args = parser.parse_args()
    if not Path(args.chromium).exists():
        raise SystemExit(f"error: no Chromium at {args.chromium} (apt-get install chromium, or pass --chromium PATH)")
    with tempfile.TemporaryDirectory(prefix="hgd-mlflow-") as tmp:
        uri = build_store(Path(tmp))
        server = subprocess.Popen([_python(), "-m", "mlflow", "ui", "--workers", "1", "--backend-store-uri", uri,
                                   "--host", "127.0.0.1", "--port", str(PORT)], cwd=tmp,
                                  stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        try:
            base = f"http://127.0.0.1:{PORT}"
            wait_for(base + "/")
            for path in screenshots(base, experiment_id(uri), args.chromium, args.out):
                print(f"{path}: {path.stat().st_size // 1024} KB")
        finally:
            server.terminate()
            server.wait(timeout=30)


if __name__ == "__main__":
    main()
