"""``piso report``: a self-contained HTML page, checked by parsing and in a real headless Chromium."""

import base64
import json
import os
import re
import shutil
import subprocess
import tempfile
from html import unescape
from html.parser import HTMLParser
from pathlib import Path

import pytest

from piso import planview
from piso.cli import main
from piso.plan import Plan

CHROMIUM = next((p for p in (shutil.which("chromium"), shutil.which("chromium-browser"),
                             "/usr/bin/chromium") if p and os.access(p, os.X_OK)), None)
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--disable-dev-shm-usage"]


class _Page(HTMLParser):
    """Every tag with its attributes, and the header and body rows of each table by id."""

    def __init__(self):
        super().__init__()
        self.tags, self.tables, self.stack = [], {}, []
        self.cell = self.row = None
        self.in_head = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        self.tags.append((tag, a))
        if tag == "table":
            self.stack.append(a.get("id", ""))
            self.tables[self.stack[-1]] = {"head": [], "rows": []}
        elif tag == "thead":
            self.in_head = True
        elif tag == "tr" and self.stack:
            self.row = []
        elif tag in ("td", "th") and self.stack:
            self.cell = []

    def handle_endtag(self, tag):
        if tag == "table" and self.stack:
            self.stack.pop()
        elif tag == "thead":
            self.in_head = False
        elif tag in ("td", "th") and self.cell is not None:
            self.row.append("".join(self.cell).strip())
            self.cell = None
        elif tag == "tr" and self.row is not None:
            self.tables[self.stack[-1]]["head" if self.in_head else "rows"].append(self.row)
            self.row = None

    def handle_data(self, data):
        if self.cell is not None:
            self.cell.append(data)


def _rows(page, tid):
    return page.tables[tid]["rows"]


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    """A real plan (bundled GW170817 example, VLA, scheduled) with an export, and its report."""
    d = tmp_path_factory.mktemp("report")
    plan = d / "plan.ecsv"
    assert main(["plan", "--example", "--method", "both", "--start", "2017-08-18T00:00", "-q", "-o", str(plan),
                 "--export", "vla-opt", str(d / "plan.txt")]) == 0
    out = d / "report.html"
    assert main(["report", str(plan), "--compare", str(d / "plan.ranked.ecsv"), "-o", str(out),
                 "--dpi", "60"]) == 0
    text = out.read_text()
    page = _Page()
    page.feed(text)
    return {"dir": d, "plan": Plan.read(plan), "path": out, "text": text, "page": page}


def test_page_needs_nothing_from_outside(report):
    page, text = report["page"], report["text"]
    imgs = [a for tag, a in page.tags if tag == "img"]
    assert len(imgs) >= 3  # sky, timeline, cumulative
    for a in imgs:
        assert a["src"].startswith("data:image/png;base64,")
        png = base64.b64decode(a["src"].split(",", 1)[1])
        assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000
    assert not [a for tag, a in page.tags if tag in ("link", "iframe", "object", "embed")]
    assert not [a for tag, a in page.tags if tag == "script" and "src" in a]
    for tag, a in page.tags:
        for k in ("src", "href", "action", "srcset", "poster"):
            v = a.get(k)
            if v is not None:
                assert v.startswith("data:") or not re.match(r"^[a-z][a-z0-9+.-]*:|^//", v, re.I), (tag, k, v)
    style = "".join(re.findall(r"<style>(.*?)</style>", text, re.S))
    assert "url(" not in style and "@import" not in style
    (csp,) = [a["content"] for tag, a in page.tags if tag == "meta" and a.get("http-equiv") ==
              "Content-Security-Policy"]
    assert "default-src 'none'" in csp
    # the export links are relative and point at the files beside the plan
    links = [a["href"] for tag, a in page.tags if tag == "a"]
    assert "plan.txt" in links
    for href in links:
        assert (report["path"].parent / href).is_file()


def test_tables_are_the_plan(report):
    page, plan = report["page"], report["plan"]
    targets = planview.targets(plan)
    scans = planview.scans(plan)
    rows = _rows(page, "p1-pointings-table")
    assert len(rows) == len(targets)
    assert [r[1] for r in rows] == [p.name for p in targets]
    assert sum(float(r[6]) for r in rows) == pytest.approx(plan.probability, rel=1e-3)
    srows = _rows(page, "p1-scans-table")
    assert len(srows) == len(scans)
    assert [r[1] for r in srows] == [s.name for s in scans]
    assert [r[2] for r in srows] == [s.kind for s in scans]
    cal = {r[0] for r in _rows(page, "p1-calibrators-table")}
    assert cal == {s.name for s in scans if not s.is_target}
    # unverified facts: every [E]/[R]-tagged source in the summary is listed
    text = unescape(report["text"])
    tagged = []

    def walk(x):
        if isinstance(x, dict):
            [walk(v) for v in x.values()]
        elif isinstance(x, list):
            [walk(v) for v in x]
        elif isinstance(x, str) and re.search(r"\[[A-Z0-9]*[ER][A-Z0-9]*\]", x):
            tagged.append(x)

    walk(plan.summary)
    assert tagged and all(t in text for t in tagged)
    assert "Warnings" in text and "Unverified facts" in text
    paste = unescape(re.search(r'<pre id="paste-text">(.*?)</pre>', report["text"], re.S).group(1))
    assert f"{len(targets)} pointings" in paste and f"first target {targets[0].name}" in paste
    assert f"probability {plan.probability:.3f}" in paste


def test_report_refuses_to_overwrite(report):
    before = report["path"].read_bytes()
    assert main(["report", str(report["dir"] / "plan.ecsv"), "-o", str(report["path"])]) == 2
    assert report["path"].read_bytes() == before
    assert main(["report", str(report["dir"] / "plan.ecsv"), "-o", str(report["dir"] / "r.pdf")]) == 2
    assert main(["report", str(report["dir"] / "plan.ecsv"), "-o", str(report["dir"] / "r2.html"),
                 "--exports", str(report["dir"] / "missing.txt")]) == 2


_PROBE = r"""<script>
window.__errors = [];
window.addEventListener('error', function (e) {
  window.__errors.push('error: ' + (e.message || (e.target && (e.target.src || e.target.href)) || e.type));
}, true);
window.addEventListener('unhandledrejection', function (e) { window.__errors.push('rejection: ' + e.reason); });
document.addEventListener('securitypolicyviolation', function (e) {
  window.__errors.push('csp: ' + e.violatedDirective + ' ' + e.blockedURI);
});
['error', 'warn'].forEach(function (level) {
  var orig = console[level];
  console[level] = function () {
    window.__errors.push('console.' + level + ': ' + Array.prototype.join.call(arguments, ' '));
    orig.apply(console, arguments);
  };
});
window.addEventListener('load', function () {
  var out = {images: [], sorts: {}};
  document.querySelectorAll('img').forEach(function (i) {
    out.images.push({id: i.id, w: i.naturalWidth, h: i.naturalHeight, complete: i.complete});
  });
  var t = document.getElementById('p1-pointings-table');
  var heads = Array.prototype.map.call(t.tHead.rows[0].cells, function (c) { return c.textContent; });
  function column(i) {
    return Array.prototype.map.call(t.tBodies[0].rows, function (r) {
      var c = r.cells[i]; return c.getAttribute('data-v') || c.textContent; });
  }
  ['probability', 'name'].forEach(function (h) {
    var i = heads.indexOf(h), th = t.tHead.rows[0].cells[i];
    th.click(); var up = column(i), aria_up = th.getAttribute('aria-sort');
    th.click(); var down = column(i), aria_down = th.getAttribute('aria-sort');
    out.sorts[h] = {up: up, down: down, aria: [aria_up, aria_down]};
  });
  out.rows = t.tBodies[0].rows.length;
  out.errors = window.__errors;
  var pre = document.createElement('pre'); pre.id = 'probe-result';
  pre.textContent = JSON.stringify(out); document.body.appendChild(pre);
});
</script>"""


def _chromium(*args, timeout=90):
    with tempfile.TemporaryDirectory(prefix="piso-chromium-") as profile:
        return subprocess.run([CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args], capture_output=True,
                              text=True, timeout=timeout, stdin=subprocess.DEVNULL)


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium not installed (Debian package 'chromium')")
def test_report_in_headless_chromium(report, tmp_path):
    text = report["text"]
    probed = tmp_path / "probed.html"
    # the probe runs first, before the page's own script, and reports into the DOM
    probed.write_text(text.replace("<head>", "<head>" + _PROBE, 1))
    proc = _chromium("--virtual-time-budget=10000", "--dump-dom", probed.as_uri())
    m = re.search(r'<pre id="probe-result">(.*?)</pre>', proc.stdout, re.S)
    assert m, proc.stderr[-2000:]
    out = json.loads(unescape(m.group(1)))
    assert out["errors"] == []
    # every figure decoded: its natural size is the PNG's own size
    pngs = [base64.b64decode(a["src"].split(",", 1)[1]) for tag, a in report["page"].tags if tag == "img"]
    assert len(out["images"]) == len(pngs) >= 3
    for img, png in zip(out["images"], pngs):
        w, h = int.from_bytes(png[16:20], "big"), int.from_bytes(png[20:24], "big")
        assert img["complete"] and (img["w"], img["h"]) == (w, h) and w > 0
    targets = planview.targets(report["plan"])
    assert out["rows"] == len(targets)
    prob = out["sorts"]["probability"]
    up = [float(v) for v in prob["up"]]
    assert up == sorted(up) and [float(v) for v in prob["down"]] == sorted(up, reverse=True)
    assert sorted(up) == sorted(p.probability for p in targets)
    assert prob["aria"] == ["ascending", "descending"]
    names = out["sorts"]["name"]
    assert names["up"] == sorted(p.name for p in targets) and names["down"] == names["up"][::-1]


@pytest.mark.skipif(CHROMIUM is None, reason="Chromium not installed (Debian package 'chromium')")
def test_report_screenshot_shows_the_page(report, tmp_path):
    from matplotlib.image import imread

    shot = tmp_path / "shot.png"
    proc = _chromium(f"--screenshot={shot}", "--window-size=1280,2000", "--hide-scrollbars",
                     report["path"].as_uri())
    assert shot.is_file(), proc.stderr[-2000:]
    img = imread(shot)
    assert img.shape[:2] == (2000, 1280)
    # not blank: text and figures give dark pixels in many rows
    dark = (img[..., :3].mean(axis=2) < 0.5).mean(axis=1)
    assert (dark > 0.005).sum() > 200
