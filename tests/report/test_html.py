"""report.html: built from the same Markdown by markdown-it-py, self-contained, and it renders in a real browser."""
from __future__ import annotations

import io
import os
import re
import shutil
import tempfile
from pathlib import Path

import pytest

from pipeline.report import html as report_html

FIG_SVG = ('<svg xmlns="http://www.w3.org/2000/svg" width="200" height="100" viewBox="0 0 200 100">'
           '<rect width="200" height="100" fill="#ffffff"/><circle cx="100" cy="50" r="40" fill="#1f77b4"/></svg>')

MD = """# Report <title>

## Summary

The obstruction first; see C05a and C12 (not C120).

<!-- volatile -->

Python 3.11; run took 12.3 s.

<!-- /volatile -->

## Ledger

| id | verdict | the paper's sentence | reading | check | measured |
|---|---|---|---|---|---|
| C05a | reproduced | “the composite closed-loop system (14) is stable” | C = I | H-inf | 1.99 < 7.5 |
| C05a | not reproduced | “the composite closed-loop system (14) is stable” | frequency | H-inf | 4.4 > 1 |
| C12 | not checkable | “compared with Case 1 <b>bold</b> & more” | - | - | - |

## 4.1 Case 1

![Fig. 3 (redrawn here): eigenvalues](case1/figures/fig3_eigenvalues.png)

*Fig. 3.* Look at it.

| design | value |
|---|---|
| b | 10 |
| a | 9 |
"""


def _site(tmp: Path) -> Path:
    (tmp / "case1" / "figures").mkdir(parents=True)
    (tmp / "case1" / "figures" / "fig3_eigenvalues.svg").write_text(FIG_SVG)
    return tmp


def test_structure(tmp_path):
    html = report_html.render(MD, _site(tmp_path), claim_ids=["C05a", "C12"])
    assert html.startswith("<!DOCTYPE html>")
    assert "<!-- volatile -->" in html and "<!-- /volatile -->" in html        # markers survive for compare
    assert '<nav class="toc">' in html and 'href="#ledger"' in html and '<h2 id="ledger">' in html
    assert html.count('id="claim-C05a"') == 1 and 'id="claim-C12"' in html      # one anchor per claim
    assert '<a href="#claim-C05a">C05a</a>' in html and "C120" in html and 'href="#claim-C120"' not in html
    assert 'class="verdict-reproduced" title="“the composite closed-loop system (14) is stable”"' in html
    # escaping is markdown-it's: text with markup in it is shown, never interpreted
    assert "<title>Report &lt;title&gt;</title>" in html and "<h1>Report &lt;title&gt;</h1>" in html
    assert "&lt;b&gt;bold&lt;/b&gt; &amp; more" in html and "<b>" not in html
    # self-contained: the figure is a data URI of its SVG; nothing refers to the network
    assert 'src="data:image/svg+xml;base64,' in html
    assert not re.search(r"""(src|href)=["']?(https?:)?//""", html)
    assert "<script>" in html and "sorted-asc" in html


def test_missing_figure_is_marked_not_fetched(tmp_path):
    html = report_html.render("![x](case9/figures/none.png)\n\n![y](https://example.org/a.png)\n", tmp_path)
    assert html.count('data-missing="true"') == 2 and "example.org" not in html


# --------------------------------------------------------------------------- real browser

CHROME_FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                "--disable-component-update", "--disable-sync", "--no-first-run", "--window-size=1280,2000"]


def _binaries():
    chrome = next((p for p in (os.environ.get("CHROMIUM"), shutil.which("chromium"), shutil.which("chromium-browser"),
                               shutil.which("google-chrome")) if p), None)
    driver = os.environ.get("CHROMEDRIVER") or shutil.which("chromedriver")
    if not chrome or not driver:
        pytest.skip(f"no Chromium available (chromium: {chrome}, chromedriver: {driver}); .ci/run installs them "
                    "with `apt-get install -y chromium chromium-driver`")
    return chrome, driver


@pytest.fixture(scope="module")
def browser():
    chrome, driver = _binaries()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    profile = tempfile.mkdtemp(prefix="report-html-chromium-")
    opts = webdriver.ChromeOptions()
    opts.binary_location = chrome
    for f in CHROME_FLAGS + [f"--user-data-dir={profile}"]:
        opts.add_argument(f)
    opts.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    drv = webdriver.Chrome(service=Service(driver), options=opts)
    try:
        yield drv
    finally:
        drv.quit()
        shutil.rmtree(profile, ignore_errors=True)


def _page(tmp_path: Path) -> Path:
    """The real report of the last `make reproduce` when there is one, else the synthetic page above."""
    root = Path(__file__).resolve().parents[2] / "artifacts"
    for cand in (root / "report.html", root / "reference" / "report.html"):
        if cand.exists():
            return cand
    p = tmp_path / "report.html"
    p.write_text(report_html.render(MD, _site(tmp_path), claim_ids=["C05a", "C12"]))
    return p


def _check_page(browser, path: Path, capsys=None) -> dict:
    from PIL import Image, ImageStat

    browser.get(path.resolve().as_uri())
    browser.execute_script("return document.readyState")
    images = browser.execute_script(
        "return Array.from(document.images).map(i => [i.alt, i.complete, i.naturalWidth, i.naturalHeight, "
        "i.getBoundingClientRect().width, i.getBoundingClientRect().height]);")
    assert images, "no images on the page"
    for alt, complete, nw, nh, w, h in images:
        assert complete and nw > 0 and nh > 0 and w > 0 and h > 0, f"image not rendered: {alt!r} {nw}x{nh} {w}x{h}"
    errors = [e for e in browser.get_log("browser") if e.get("level") == "SEVERE"]
    assert not errors, f"console errors: {errors}"
    # sortable: clicking a header reorders rows without a console error
    browser.execute_script("var th = document.querySelector('thead th'); if (th) th.click();")
    assert not [e for e in browser.get_log("browser") if e.get("level") == "SEVERE"]
    png = browser.get_screenshot_as_png()
    img = Image.open(io.BytesIO(png)).convert("L")
    stat = ImageStat.Stat(img)
    hist = img.histogram()
    non_white = 1 - hist[255] / sum(hist)
    info = {"page": str(path), "size": img.size, "mean": round(stat.mean[0], 2), "stddev": round(stat.stddev[0], 2),
            "non_white_fraction": round(non_white, 4), "images": len(images)}
    print(f"screenshot {info}")
    assert img.size[0] > 200 and img.size[1] > 200
    assert stat.stddev[0] > 5 and 0.005 < non_white < 0.95, f"blank-looking screenshot: {info}"
    return info


def test_renders_in_chromium(browser, tmp_path):
    _check_page(browser, _page(tmp_path))


def test_blank_page_is_detected(browser, tmp_path):
    """The screenshot check can fail: a page with nothing on it is refused."""
    p = tmp_path / "blank.html"
    p.write_text('<!DOCTYPE html><html><body><img alt="x" src="data:image/svg+xml;base64,'
                 + __import__("base64").b64encode(b'<svg xmlns="http://www.w3.org/2000/svg" width="10" '
                                                  b'height="10"><rect width="10" height="10" fill="#fff"/></svg>')
                 .decode() + '"></body></html>')
    with pytest.raises(AssertionError, match="blank-looking"):
        _check_page(browser, p)


def test_broken_image_is_detected(browser, tmp_path):
    p = tmp_path / "broken.html"
    p.write_text('<!DOCTYPE html><html><body><h1>x</h1><img alt="gone" src="data:image/png;base64,AAAA"></body></html>')
    with pytest.raises(AssertionError, match="image not rendered"):
        _check_page(browser, p)


def test_tables_sort_and_claims_link_in_the_browser(browser, tmp_path):
    p = tmp_path / "r.html"
    p.write_text(report_html.render(MD, _site(tmp_path), claim_ids=["C05a", "C12"]))
    browser.get(p.as_uri())
    col = "Array.from(document.querySelectorAll('table')[1].tBodies[0].rows).map(r => r.cells[1].textContent)"
    assert browser.execute_script(f"return {col};") == ["10", "9"]
    browser.execute_script("document.querySelectorAll('table')[1].querySelectorAll('thead th')[1].click();")
    assert browser.execute_script(f"return {col};") == ["9", "10"]          # numeric, ascending
    browser.execute_script("document.querySelectorAll('table')[1].querySelectorAll('thead th')[1].click();")
    assert browser.execute_script(f"return {col};") == ["10", "9"]
    browser.execute_script("document.querySelector('a[href=\"#claim-C12\"]').click();")
    assert browser.execute_script("return location.hash;") == "#claim-C12"
    assert browser.execute_script("return document.querySelector(':target').tagName;") == "TR"


def test_shortened_cells_carry_the_full_text_and_png_is_inlined_light(tmp_path):
    from PIL import Image

    fig = tmp_path / "case1" / "figures"
    fig.mkdir(parents=True)
    rng = __import__("numpy").random.default_rng(0)
    Image.fromarray(rng.integers(0, 255, (60, 80, 3), dtype="uint8")).save(fig / "x.png")
    md = ("| id | the paper's sentence | measured | verdict |\n|---|---|---|---|\n"
          "| C01 | “short ...” | 1.5 < 2 ... | reproduced |\n| C01 |  | 3 | not reproduced |\n\n"
          "![x](case1/figures/x.png)\n")
    html = report_html.render(md, tmp_path, claim_ids=["C01"],
                              full_texts={"1.5 < 2 ...": "1.5 < 2 and the rest", "“short ...”": "“short and long”"})
    assert 'title="1.5 &lt; 2 and the rest"' in html
    assert html.count('title="“short and long”"') == 3        # the sentence cell and both verdicts
    assert "data:image/png;base64," in html
    first = report_html._light_png(fig / "x.png")
    assert first == report_html._light_png(fig / "x.png") and first[:8] == b"\x89PNG\r\n\x1a\n"
