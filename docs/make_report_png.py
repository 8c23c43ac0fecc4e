"""Render docs/report.png: the first page of the report (outputs/report/report.md), as a browser shows it.

    python docs/make_report_png.py [REPORT.md] [OUT.png]

Converts the markdown to HTML with python-markdown (the `docs` extra: pip install -e .[docs])
and screenshots it with a headless Chromium (`apt-get install chromium`). A docs tool only:
neither the library, the pipeline nor CI needs either.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import markdown

ROOT = Path(__file__).resolve().parent.parent
REPORT = Path(sys.argv[1]) if len(sys.argv) > 1 else ROOT / "outputs" / "report" / "report.md"
OUT = Path(sys.argv[2]) if len(sys.argv) > 2 else ROOT / "docs" / "report.png"
PAGE = (1100, 1500)  # px: the browser window, so "the first page"

STYLE = """
body { font-family: -apple-system, "Segoe UI", Helvetica, Arial, sans-serif; font-size: 15px; line-height: 1.5;
       color: #1f2328; max-width: 1020px; margin: 24px auto; padding: 0 24px; }
h1 { font-size: 28px; border-bottom: 1px solid #d1d9e0; padding-bottom: 6px; }
h2 { font-size: 21px; border-bottom: 1px solid #d1d9e0; padding-bottom: 4px; margin-top: 28px; }
table { border-collapse: collapse; margin: 12px 0; font-size: 13px; }
th, td { border: 1px solid #d1d9e0; padding: 4px 10px; }
tr:nth-child(2n) { background: #f6f8fa; }
code { background: #eff1f3; padding: 1px 4px; border-radius: 4px; font-size: 13px; }
img { max-width: 100%; }
"""


def main() -> None:
    browser = next((b for b in ("chromium", "chromium-browser", "google-chrome") if shutil.which(b)), None)
    if browser is None:
        raise SystemExit("no headless Chromium on PATH (apt-get install chromium)")
    if not REPORT.exists():
        raise SystemExit(f"{REPORT} is missing: run the report stage (dvc repro report) first")
    body = markdown.markdown(REPORT.read_text(), extensions=["tables"])
    html = (f'<!doctype html><html><head><meta charset="utf-8"><base href="{REPORT.parent.resolve().as_uri()}/">'
            f"<style>{STYLE}</style></head><body>{body}</body></html>")
    with tempfile.TemporaryDirectory() as tmp:
        page = Path(tmp) / "report.html"
        page.write_text(html, encoding="utf-8")
        subprocess.run([browser, "--headless", "--no-sandbox", "--disable-gpu", "--hide-scrollbars",
                        f"--window-size={PAGE[0]},{PAGE[1]}", f"--screenshot={OUT.resolve()}", page.as_uri()],
                       check=True, capture_output=True, timeout=120)
    print(f"wrote {OUT}")


if __name__ == "__main__":
    main()
