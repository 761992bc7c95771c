"""The leaderboard site without a browser: its pages and numbers, escaping, links, the out folder."""

from __future__ import annotations

import re
from html.parser import HTMLParser
from pathlib import Path

import pytest
from site_helpers import HOSTILE_DATASET, HOSTILE_META, JS_URL, LEADERBOARDS, PAYLOAD, hostile_board

from bimanual_bench.cli import main
from bimanual_bench.leaderboard import load_entries
from bimanual_bench.leaderboard.figures import FIGURES, FIGURES_DIR
from bimanual_bench.leaderboard.render import ranked, superseded_by
from bimanual_bench.leaderboard.site import MARKER, SiteError, build_site, href, site_files
from bimanual_bench.scoring.report import PAPER_TABLE_I_F1


class _Tags(HTMLParser):
    """Every start tag with its attributes, and the text."""

    def __init__(self):
        super().__init__()
        self.tags: list[tuple[str, dict]] = []
        self.text: list[str] = []

    def handle_starttag(self, tag, attrs):
        self.tags.append((tag, dict(attrs)))

    def handle_data(self, data):
        self.text.append(data)


def _parse(html: bytes) -> _Tags:
    p = _Tags()
    p.feed(html.decode("utf-8"))
    return p


@pytest.fixture(scope="module")
def committed():
    return load_entries(LEADERBOARDS)


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    lb = hostile_board(tmp_path_factory.mktemp("hostile"))
    boards = load_entries(lb)
    boards[HOSTILE_DATASET][0].meta["code"] = JS_URL  # past validation, as a renderer must not rely on it
    return site_files(boards)


def test_the_site_has_every_page(committed):
    files = site_files(committed)
    pages = sorted(n for n in files if n.endswith(".html"))
    expected = ["index.html"] + [
        p
        for ds in sorted(committed)
        for p in [f"{ds}/index.html", *sorted(f"{ds}/entries/{e.name}.html" for e in committed[ds])]
    ]
    assert sorted(pages) == sorted(expected)
    assert len(pages) == 1 + len(committed) + sum(len(v) for v in committed.values())
    assert {f"{ds}/{FIGURES_DIR}/{n}" for ds in committed for n in FIGURES} <= set(files)
    assert files["assets/sort.js"].startswith(b"/*") and b"aria-sort" in files["assets/sort.js"]


def test_every_relative_link_and_image_is_a_file_of_the_site(committed):
    files = site_files(committed)
    checked = 0
    for name, data in files.items():
        if not name.endswith(".html"):
            continue
        for tag, attrs in _parse(data).tags:
            url = attrs.get("href") if tag in ("a", "link") else attrs.get("src") if tag in ("img", "script") else None
            if url is None or url.startswith(("http://", "https://")):
                continue
            assert ":" not in url.split("/")[0], f"{name}: {tag} {url!r} is neither relative nor http(s)"
            target = (Path("/") / name).parent.joinpath(url.split("#")[0]).resolve().relative_to("/").as_posix()
            assert target in files, f"{name}: {tag} {url!r} leads to {target}, which the site does not have"
            checked += 1
    pages, entries = len([n for n in files if n.endswith(".html")]), sum(len(v) for v in committed.values())
    superseded = sum(1 for ds in committed if superseded_by(ds))
    # every page: style sheet, breadcrumb; the index: each dataset; a dataset: its entries, 3 figures, the script;
    # an entry: its dataset in the breadcrumb; a superseded dataset: its successor; the robustness figure
    robustness = sum(1 for n in files if n.endswith("/robustness.svg"))  # the track's figure, where it exists
    assert checked == 2 * pages + len(committed) + entries + 4 * len(committed) + entries + superseded + robustness


def test_the_ranked_table_shows_each_entry_with_its_numbers(committed):
    files = site_files(committed)
    page = files["bimacs-sim-v2/index.html"].decode()
    best = ranked(committed["bimacs-sim-v2"])[0]
    assert best.name == "reference"
    row = page.split('href="entries/reference.html"')[1].split("</tr>")[0]
    assert f'data-value="{best.scores["top1_macro_f1"]!r}"' in row
    assert f"{best.scores['top1_macro_f1']:.3f} ± {best.scores['top1_macro_f1_seed_std']:.3f}" in row
    assert "quick" in row and "AMD EPYC, 2 logical CPUs, Linux" in row  # the preset and the hardware
    headers = re.findall(r'<th scope="col" aria-sort="(\w+)"><button type="button">([^<]+)</button>', page)
    assert headers[0] == ("ascending", "#") and all(s == "none" for s, _ in headers[1:])
    assert [h for _, h in headers] == [
        "#", "top-1 macro F1", "95 % interval", "vs the entry above", "runs", "top-3 macro F1", "F1@10", "F1@25",
        "F1@50", "latency ms, median", "latency ms, p95", "parameters",
    ]  # fmt: skip


def test_an_entry_page_holds_its_table_i_folds_and_confusion(committed):
    entry = next(e for e in committed["bimacs-sim-v1"] if e.name == "contact")  # a one-run entry: its report is whole
    page = site_files({"bimacs-sim-v1": [entry]})["bimacs-sim-v1/entries/contact.html"].decode()
    cut = page.split('<th scope="row">cut</th>')[1].split("</tr>")[0]
    values = re.findall(r'<td class="num">([^<]+)</td>', cut)
    f1 = entry.scores["top1"]["per_class"]["cut"]
    assert values == [
        f"{f1['support']:,}", f"{f1['precision']:.3f}", f"{f1['recall']:.3f}", f"{f1['f1']:.3f}",
        f"{entry.scores['top3']['per_class']['cut']['f1']:.3f}", "0.700", "0.830",
    ]  # fmt: skip
    assert PAPER_TABLE_I_F1["cut"] == (0.70, 0.83)
    fold3 = page.split('<th scope="row">3</th>')[1].split("</tr>")[0]
    assert f"{entry.scores['per_fold']['3']['top1_macro_f1']:.3f}" in fold3
    assert f"{entry.meta['validation']['3']['top1_macro_f1']:.3f}" in fold3
    idle_row = page.split('<table class="confusion">')[1].split('<th scope="row">idle</th>')[1].split("</tr>")[0]
    assert re.findall(r">([0-9.]+)</td>", idle_row)[0] == f"{100 * entry.scores['confusion_top1'][0][0]:.1f}"
    assert "1.47 / 2.66" in page and "124,942" in page  # latency (1.474 / 2.656 ms in its meta.json), parameters


def test_hostile_metadata_is_text_and_no_javascript_url_is_a_link(hostile):
    for name in ("index.html", f"{HOSTILE_DATASET}/index.html", f"{HOSTILE_DATASET}/entries/hostile.html"):
        parsed = _parse(hostile[name])
        tags = {t for t, _ in parsed.tags}
        assert not tags & {"iframe", "svg", "b"}, f"{name}: hostile markup became elements: {tags}"
        for tag, attrs in parsed.tags:
            assert not any(k.startswith("on") for k in attrs), f"{name}: <{tag}> has an event handler {attrs}"
            for k in ("href", "src"):
                assert not (attrs.get(k) or "").lower().startswith("javascript"), f"{name}: <{tag} {k}={attrs[k]!r}>"
            if tag == "script":
                assert attrs == {"src": "../assets/sort.js"}, f"{name}: a script other than the site's: {attrs}"
            if tag == "img":
                assert attrs["src"].startswith("_figures/"), f"{name}: an image other than the figures: {attrs}"
    page = hostile[f"{HOSTILE_DATASET}/entries/hostile.html"].decode()
    text = "".join(_parse(hostile[f"{HOSTILE_DATASET}/entries/hostile.html"]).text)
    for field in ("method", "description", "notes", "authors", "hardware", "preset"):
        assert HOSTILE_META[field] in text, f"the {field} is not shown as its literal text"
    assert JS_URL in text and f'href="{JS_URL}' not in page
    assert "&lt;script&gt;" in page and PAYLOAD not in page
    # the http(s) paper link stays a link, its quotes escaped inside the attribute
    assert 'href="https://example.org/&#34;&gt;&lt;script&gt;window.__pwned=7&lt;/script&gt;"' in page


def test_only_http_links_become_hrefs():
    assert href("https://example.org/x") == "https://example.org/x"
    for bad in ("javascript:alert(1)", "JavaScript:alert(1)", "data:text/html,x", "baselines/template.py", None, 3):
        assert href(bad) is None


def test_validation_refuses_a_javascript_code_link(tmp_path):
    lb = hostile_board(tmp_path, code=JS_URL)
    with pytest.raises(Exception, match=r"hostile/meta\.json: field 'code' must be an http\(s\):// link"):
        load_entries(lb)


def test_the_site_command_builds_and_replaces_only_its_own_folder(tmp_path, capsys):
    lb = hostile_board(tmp_path)
    out = tmp_path / "site"
    assert main(["leaderboard", "site", "--out", str(out), "--leaderboard", str(lb)]) == 0
    assert "3 pages, 3 figures" in capsys.readouterr().out
    assert (out / MARKER).is_file() and (out / HOSTILE_DATASET / "entries" / "hostile.html").is_file()
    (out / "stale.html").write_text("old")
    build_site(out, lb)  # a site built before is replaced whole
    assert not (out / "stale.html").exists() and (out / "index.html").is_file()
    other = tmp_path / "mine"
    other.mkdir()
    (other / "notes.txt").write_text("keep")
    with pytest.raises(SiteError, match=rf"{re.escape(str(other))}: exists and is not a site built by"):
        build_site(other, lb)
    assert (other / "notes.txt").read_text() == "keep"


def test_every_template_is_package_data():
    """A wheel (not only an editable install) must carry the templates: pyproject's package-data covers each."""
    import fnmatch

    tomllib = pytest.importorskip("tomllib")
    from builders import REPO

    patterns = tomllib.loads((REPO / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    folder = REPO / "bimanual_bench" / "leaderboard"
    files = [p.relative_to(folder).as_posix() for p in (folder / "templates").rglob("*") if p.is_file()]
    assert len(files) >= 6 and "templates/static/sort.js" in files
    for name in files:
        assert any(fnmatch.fnmatch(name, pat) for pat in patterns["bimanual_bench.leaderboard"]), name


def test_the_robustness_figure_joins_the_dataset_page_once_it_exists(monkeypatch, tmp_path):
    from bimanual_bench.leaderboard import site

    lb = hostile_board(tmp_path)
    boards = load_entries(lb)
    assert site.robustness_figure(HOSTILE_DATASET, boards[HOSTILE_DATASET]) is None  # no entry has the track's files
    assert f"{HOSTILE_DATASET}/robustness.svg" not in site_files(boards)
    svg = '<svg xmlns="http://www.w3.org/2000/svg" width="200" height="200"/>'
    monkeypatch.setattr(site, "robustness_figure", lambda dataset_id, entries: svg)
    files = site_files(boards)
    assert files[f"{HOSTILE_DATASET}/robustness.svg"] == svg.encode()
    assert '<img src="robustness.svg" alt="Robustness track:' in files[f"{HOSTILE_DATASET}/index.html"].decode()
