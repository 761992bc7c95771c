"""The leaderboard site in a real browser: headless Chromium (Debian's ``chromium`` and ``chromium-driver``) driven by
Selenium, from disk (``file://``) as a reader opens it.

Every page loads with no console message of level SEVERE (a script error, a failed load, a Content-Security-Policy
violation), every link and image resolves, the style sheet applies; sorting reorders the rows by the column's
values; a hostile entry's markup stays text and no script of it runs; a screenshot of the index is kept in the
test's tmp folder. Skipped, with the reason, where the browser or Selenium is absent, unless
``BIMANUAL_BENCH_REQUIRE_BROWSER=1`` (set by ``.ci/run``), where that is a failure.
"""

from __future__ import annotations

import os
import shutil
import struct
from pathlib import Path
from urllib.parse import unquote, urlparse

import pytest
from site_helpers import HOSTILE_DATASET, HOSTILE_META, JS_URL, LEADERBOARDS, hostile_board

from bimanual_bench.leaderboard import load_entries
from bimanual_bench.leaderboard.render import ranks
from bimanual_bench.leaderboard.site import build_site

CHROMIUM = os.environ.get("BIMANUAL_BENCH_CHROMIUM") or shutil.which("chromium") or shutil.which("chromium-browser")
DRIVER = os.environ.get("BIMANUAL_BENCH_CHROMEDRIVER") or shutil.which("chromedriver")
WINDOW = (1280, 900)


def _missing() -> str | None:
    try:
        import selenium  # noqa: F401
    except ImportError:
        return "Selenium is not installed (pip install -e '.[dev]')"
    if not CHROMIUM or not DRIVER:
        return (
            "no headless Chromium: install Debian's packages (apt-get install chromium chromium-driver), or set "
            "BIMANUAL_BENCH_CHROMIUM and BIMANUAL_BENCH_CHROMEDRIVER"
        )
    return None


def _skip_or_fail():
    reason = _missing()
    if reason:
        if os.environ.get("BIMANUAL_BENCH_REQUIRE_BROWSER") == "1":
            pytest.fail(f"BIMANUAL_BENCH_REQUIRE_BROWSER=1 but {reason}")
        pytest.skip(reason)


@pytest.fixture(scope="module")
def browser():
    _skip_or_fail()
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service

    options = webdriver.ChromeOptions()
    options.binary_location = CHROMIUM
    for arg in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage", "--no-first-run"):
        options.add_argument(arg)
    options.add_argument(f"--window-size={WINDOW[0]},{WINDOW[1]}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    driver = webdriver.Chrome(options=options, service=Service(executable_path=DRIVER))  # no driver download
    driver.set_page_load_timeout(30)
    yield driver
    driver.quit()


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("built") / "site"
    build_site(out, LEADERBOARDS)
    return out


def _open(driver, path: Path) -> list[dict]:
    """Load ``path``; return the console messages of level SEVERE it logged."""
    driver.get_log("browser")  # drop what an earlier page left
    driver.get(path.as_uri())
    from selenium.webdriver.support.ui import WebDriverWait

    # get() returns at the load event; on a busy machine chromedriver has been seen to return at 'interactive'
    WebDriverWait(driver, 30).until(lambda d: d.execute_script("return document.readyState") == "complete")
    return [m for m in driver.get_log("browser") if m["level"] == "SEVERE"]


def _check_page(driver, path: Path) -> int:
    """Load a page; fail on a console error, a link to a missing file, an image that did not load, a style sheet
    that did not apply. Returns how many links and images it checked."""
    errors = _open(driver, path)
    assert not errors, f"{path}: console errors {errors}"
    links = driver.execute_script("return Array.from(document.querySelectorAll('a[href]'), a => a.href)")
    for link in links:
        url = urlparse(link)
        assert url.scheme in ("file", "http", "https"), f"{path}: link {link!r} is not file or http(s)"
        if url.scheme == "file":
            assert Path(unquote(url.path)).is_file(), f"{path}: link {link!r} leads to no file"
    images = driver.execute_script(
        "return Array.from(document.images, i => [i.src, i.complete, i.naturalWidth, i.naturalHeight])"
    )
    for src, complete, width, height in images:
        assert complete and width > 100 and height > 100, f"{path}: image {src} did not load ({width}x{height})"
    width = driver.execute_script("return getComputedStyle(document.body).maxWidth")
    assert width == "1280px", f"{path}: the style sheet did not apply (body max-width {width})"
    return len(links) + len(images)


def test_every_page_loads_and_every_link_and_image_resolves(browser, built):
    pages = sorted(built.rglob("*.html"))
    boards = load_entries(LEADERBOARDS)
    assert len(pages) == 1 + len(boards) + sum(len(v) for v in boards.values())
    checked = sum(_check_page(browser, page) for page in pages)
    assert checked >= 2 * len(pages)


def _column(driver, index: int) -> list[str]:
    return driver.execute_script(
        "return Array.from(document.querySelectorAll('#ranked tbody tr'), r => r.cells[arguments[0]].textContent)",
        index,
    )


def _header(driver, label: str):
    from selenium.webdriver.common.by import By

    return driver.find_element(By.XPATH, f"//table[@id='ranked']//th[button[normalize-space()='{label}']]")


def test_sorting_reorders_the_rows_by_mouse_and_keyboard(browser, built):
    from selenium.webdriver.common.keys import Keys

    dataset = "bimacs-sim-v1"
    order, numbers, _ = ranks(load_entries(LEADERBOARDS)[dataset])
    assert not _open(browser, built / dataset / "index.html")
    ranked_names = [e.name for e in order]
    assert _column(browser, 1) == ranked_names

    top3 = _header(browser, "top-3 macro F1")
    top3.find_element("tag name", "button").click()
    by_top3 = sorted(order, key=lambda e: e.scores["top3_macro_f1"])  # stable: ties keep the ranked order
    assert _column(browser, 1) == [e.name for e in by_top3]
    assert _column(browser, 8) == [f"{e.scores['top3_macro_f1']:.3f}" for e in by_top3]
    assert top3.get_attribute("aria-sort") == "ascending"
    assert _header(browser, "#").get_attribute("aria-sort") == "none"
    top3.find_element("tag name", "button").click()
    assert _column(browser, 1) == [e.name for e in sorted(order, key=lambda e: -e.scores["top3_macro_f1"])]
    assert top3.get_attribute("aria-sort") == "descending"

    latency = _header(browser, "latency ms, median").find_element("tag name", "button")
    latency.send_keys(Keys.ENTER)  # the keyboard: Enter on the focused header button
    by_latency = [e.name for e in sorted(order, key=lambda e: e.meta["latency_ms_median"])]
    assert by_latency[0] == "template" and _column(browser, 1) == by_latency
    latency.send_keys(Keys.SPACE)
    # descending; the tie (no-temporal and pyg-gine, both 1.33 ms) keeps the ranked order both ways
    assert _column(browser, 1) == [e.name for e in sorted(order, key=lambda e: -e.meta["latency_ms_median"])]
    assert browser.find_element("id", "sort-status").get_attribute("textContent") == (
        "Sorted by latency ms, median, descending."
    )

    params = _header(browser, "parameters").find_element("tag name", "button")
    params.click()
    by_params = sorted(order, key=lambda e: e.meta["parameters"])
    assert _column(browser, 1) == [e.name for e in by_params]
    assert _column(browser, 16)[0] == f"{by_params[0].meta['parameters']:,}" == "3,598"

    rank = _header(browser, "#").find_element("tag name", "button")
    rank.click()
    rank.click()
    assert _column(browser, 0) == [str(n) for n in numbers][::-1]  # descending rank: the table upside down
    rank.click()
    assert _column(browser, 1) == ranked_names


def test_a_hostile_entry_renders_inert(browser, tmp_path):
    from selenium.common.exceptions import NoAlertPresentException

    lb = hostile_board(tmp_path)
    boards = load_entries(lb)
    boards[HOSTILE_DATASET][0].meta["code"] = JS_URL  # past validation, which refuses it (test_leaderboard_site)
    out = tmp_path / "site"
    build_site(out, boards=boards)
    for page in (out / "index.html", out / HOSTILE_DATASET / "index.html", out / HOSTILE_DATASET / "entries" /
                 "hostile.html"):  # fmt: skip
        _check_page(browser, page)
        with pytest.raises(NoAlertPresentException):
            browser.switch_to.alert  # noqa: B018 (no dialog opened)
        assert browser.execute_script("return window.__pwned === undefined"), f"{page}: a hostile script ran"
        scripts = browser.execute_script("return Array.from(document.scripts, s => s.getAttribute('src'))")
        assert scripts in ([], ["../assets/sort.js"]), f"{page}: scripts {scripts}"
        handlers = browser.execute_script(
            "return Array.from(document.querySelectorAll('*')).flatMap(e => Array.from(e.attributes)"
            ".filter(a => a.name.startsWith('on')).map(a => e.tagName + ' ' + a.name))"
        )
        assert handlers == [], f"{page}: event handlers {handlers}"
        assert browser.execute_script("return document.querySelectorAll('iframe, svg, b').length") == 0
        js_links = browser.execute_script(
            "return Array.from(document.links).filter(a => !/^(file|https?):/.test(a.href)).map(a => a.href)"
        )
        assert js_links == [], f"{page}: links {js_links}"
    text = browser.execute_script("return document.body.innerText")
    for field in ("method", "description", "authors", "hardware", "preset"):
        assert HOSTILE_META[field] in text, f"the {field} is not its literal text on the entry page"
    assert JS_URL in text  # the code link, shown as text


def _png_size(data: bytes) -> tuple[int, int]:
    assert data[:8] == b"\x89PNG\r\n\x1a\n", "not a PNG"
    return struct.unpack(">II", data[16:24])


def test_a_screenshot_of_the_index(browser, built, tmp_path):
    assert not _open(browser, built / "bimacs-sim-v2" / "index.html")
    assert not _open(browser, built / "index.html")
    shot = tmp_path / "index.png"
    assert browser.save_screenshot(str(shot))
    data = shot.read_bytes()
    width, height = _png_size(data)
    inner = browser.execute_script("return [window.innerWidth, window.innerHeight]")
    assert (width, height) == tuple(inner) and width == WINDOW[0]
    assert 10_000 < len(data) < 2_000_000, f"{shot}: {len(data)} bytes"
    print(f"screenshot of the index: {shot} ({width}x{height}, {len(data)} bytes)")
