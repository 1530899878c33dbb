"""Make docs/report-top.png, the README's picture of the top of a real report.

    .venv/bin/vpr --lake lake pipeline -d corridor --data-dir ../shared/datasets/vpr-bench
    .venv/bin/vpr --lake lake pipeline -d SPEDTEST --data-dir ../shared/datasets/vpr-bench
    .venv/bin/python docs/screenshot.py --lake lake

writes reports/corridor+spedtest.html from the lake (run from the repository root, so the
report's header names the lake as `lake`, not a temporary folder) and photographs its top in
headless Chromium (1280 x 900), the same way tests/test_report_browser.py drives it.
"""

from __future__ import annotations

import argparse
import base64
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from tests.test_report_browser import chromium_binary, launch, open_page  # noqa: E402
from vpr_analytics.engine import Engine  # noqa: E402
from vpr_analytics.lake import Lake  # noqa: E402
from vpr_analytics.report.build import write_report  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--lake", type=Path, default=Path("lake"))
    parser.add_argument("--dataset", action="append", default=None, help="default: corridor and spedtest")
    parser.add_argument("--report", type=Path, default=Path("reports/corridor+spedtest.html"))
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "report-top.png")
    args = parser.parse_args()
    datasets = args.dataset or ["corridor", "spedtest"]
    with Engine(args.lake) as engine:
        write_report(engine, Lake(args.lake), datasets, args.report)
    with launch(chromium_binary()) as browser:
        open_page(browser, args.report)
        state = browser.wait_for("document.body.getAttribute('data-charts')")
        if state != "done":
            raise SystemExit(f"the report's charts did not render: {state}")
        browser.evaluate("window.scrollTo(0, 0)")
        browser.call("Emulation.setDeviceMetricsOverride", width=1280, height=900, deviceScaleFactor=1, mobile=False)
        shot = base64.b64decode(browser.call("Page.captureScreenshot", format="png")["data"])
    args.out.write_bytes(shot)
    print(f"wrote {args.out} ({len(shot) / 1e3:.0f} kB) from {args.report}")


if __name__ == "__main__":
    main()
