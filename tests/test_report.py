"""The HTML report (analysis.report): built from real figures and tables, opened in a real
headless Chromium that must find every image decoded, every table with rows, no script error
and no broken link; and the checks themselves fail on a broken image and a broken link."""
from pathlib import Path

import pandas as pd
import pytest

from analysis import figures, report, tables

pytestmark = pytest.mark.skipif(report.chromium_binary() is None,
                                reason="needs Chromium (.ci/run installs Debian's package)")


def results_folder(root: Path):
    rows = [{"experiment": "e", "suite": "gym", "task": "HalfCheetah-v5", "variant": v,
             "algo": v, "seed": s, "step": step, "return": step / 100 * (2 if v == "ebp" else 1),
             "status": "finished", "diverged": False, "budget": 2000}
            for v in ("ebp", "td3") for s in (0, 1) for step in (0, 1000, 2000)]
    tidy = pd.DataFrame(rows)
    figures.learning_curve_grid(tidy, root / "figures" / "e_learning_curves",
                                tasks=["HalfCheetah-v5"], variants=["td3", "ebp"])
    tables.results_table(tidy, [1000, 2000], ["td3", "ebp"], ["HalfCheetah-v5"],
                         root / "tables" / "e_results")
    layout = {"e": {"description": "a tiny experiment",
                    "tables": [str(root / "tables" / "e_results")],
                    "figures": [str(root / "figures" / "e_learning_curves"),
                                str(root / "figures" / "e_ablation")]}}  # the last one missing
    page = report.build_report(root / "report" / "index.html", root, layout,
                               {"experiments": {"e": {}}}, [], captions_path=Path(
                                   "tables/paper/captions.yaml"))
    return page


def test_the_report_opens_clean_in_a_real_browser(tmp_path):
    page = results_folder(tmp_path)
    text = page.read_text()
    assert "missing: e_ablation.png" in text and "Paper: " not in text.split("e_results")[0]
    shot = tmp_path / "screenshot.png"
    assert report.check_in_browser(page, screenshot=shot) == []
    assert shot.stat().st_size > 10_000


def test_a_broken_image_and_a_broken_link_are_found(tmp_path):
    png = tmp_path / "figures" / "e_learning_curves.png"
    results_folder(tmp_path)
    png.write_bytes(b"\x89PNG\r\n\x1a\n not really a png")
    page = results_folder_with_existing(tmp_path)
    (tmp_path / "tables" / "e_results.csv").unlink()
    problems = report.check_in_browser(page)
    assert any(p.startswith("image does not decode: e_learning_curves") for p in problems)
    assert any(p.startswith("broken link: ../tables/e_results.csv") for p in problems)


def results_folder_with_existing(root: Path):
    """The report of root as it is now (figures and tables not redrawn)."""
    layout = {"e": {"description": "", "tables": [str(root / "tables" / "e_results")],
                    "figures": [str(root / "figures" / "e_learning_curves")]}}
    return report.build_report(root / "report" / "index.html", root, layout, {}, [])


def test_markdown_tables_become_html_tables_and_notes():
    out = report.markdown_to_html("| a | b |\n|---|---|\n| **1** | 2 |\n\nA note.\n", "t")
    assert '<table id="t">' in out and "<th>a</th>" in out and "<td>1</td>" in out
    assert '<p class="note">A note.</p>' in out
