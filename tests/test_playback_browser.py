"""playback.html opens offline in a real browser: the scene renders and the animation controls exist.

A short simulation writes the page; headless Chromium (Debian's ``chromium``) loads it from
file:// with every host name unresolvable and a dead proxy, so anything fetched from the
network would fail. The expectations are independent of the page: two baselines are
screenshotted by the same browser in the same test -- a blank page ("not blank") and an empty
Meshcat page (``Meshcat().StaticHtml()`` with nothing set: the viewer's own background, grid
and axes only) -- and the arm's own material colour (models/arm.py ``arm_blue``) must appear well
above the empty viewer's count, which only WebGL drawing the recorded robot can produce.
"""
import importlib.util
import re
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parent.parent

# Offline on purpose: no resolver, no proxy that works, no background services.
OFFLINE_FLAGS = ("--host-resolver-rules=MAP * ~NOTFOUND", "--proxy-server=http://127.0.0.1:9",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync",
                 "--disable-quic", "--no-first-run")
BUDGET_MS = 4000
SIZE = (1280, 800)

# "Not blank": a blank page has one colour and zero spread; the rendered scene (gradient
# background, shaded arm, table, plate) has thousands of colours (2394 measured for the default
# camera at 1280x800) and a grey-level spread of ~36.
MIN_COLOURS = 200
MIN_STD = 10.0
# Pixels of the arm's blue links (rgba 0.25 0.45 0.75, shaded): blue well above red and green;
# the grey-blue background gradient stays within 15 of red. Measured at the default camera:
# 1657 with the run's scene, 161 for the empty viewer (its blue world Z axis line).
MIN_ARM_BLUE_PX = 300


def _screenshot_module():
    spec = importlib.util.spec_from_file_location("screwcell_docs_screenshot", ROOT / "docs" / "screenshot.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


shot = _screenshot_module()


def _chromium_cmd(browser, url, profile, *extra):
    return [browser, "--headless", "--no-sandbox", "--disable-gpu", *OFFLINE_FLAGS, f"--user-data-dir={profile}",
            f"--virtual-time-budget={BUDGET_MS}", f"--window-size={SIZE[0]},{SIZE[1]}", *extra, url]


class _Shot:
    """One headless Chromium run (screenshot + DOM dump), started now and collected later, so the
    baselines render while the simulation runs."""

    def __init__(self, browser, page: Path, png: Path):
        self.png, self.dom = png, png.with_suffix(".dom.html")
        self._profile = tempfile.TemporaryDirectory(prefix="screwcell-chromium-")
        cmd = _chromium_cmd(browser, page.resolve().as_uri(), self._profile.name, f"--screenshot={png}", "--dump-dom")
        with open(self.dom, "w") as out:  # a file, not a pipe: a multi-MB DOM would block on a full pipe
            self._proc = subprocess.Popen(cmd, stdout=out, stderr=subprocess.DEVNULL)

    def result(self):
        try:
            rc = self._proc.wait(timeout=120)
        finally:
            self._profile.cleanup()
        assert rc == 0, f"chromium exited with {rc}"
        return _png_stats(self.png), self.dom.read_text()


def _png_stats(path):
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_COLOR)
    assert img is not None, f"{path}: chromium wrote no readable PNG"
    rgb = img[:, :, ::-1].astype(int)
    r, g, b = rgb[..., 0], rgb[..., 1], rgb[..., 2]
    return {"shape": rgb.shape, "colours": len(np.unique(rgb.reshape(-1, 3), axis=0)), "std": float(rgb.std()),
            "arm_blue_px": int((((b - r) > 60) & ((b - g) > 30)).sum())}


@pytest.fixture(scope="module")
def browser():
    b = shot.find_chromium()
    if b is None:
        pytest.skip("no chromium binary on PATH (Debian: apt-get install chromium; .ci/run installs it)")
    return b


@pytest.fixture(scope="module")
def baselines(browser, tmp_path_factory):
    """Blank page and empty Meshcat viewer, rendering in the background from the start."""
    from pydrake.geometry import Meshcat, MeshcatParams

    d = tmp_path_factory.mktemp("baselines")
    blank = d / "blank.html"
    blank.write_text("<!DOCTYPE html><html><head><meta charset=utf-8><title>blank</title></head><body></body></html>")
    empty = d / "empty_viewer.html"
    empty.write_text(Meshcat(MeshcatParams(host="localhost")).StaticHtml())
    return {name: _Shot(browser, page, d / f"{name}.png") for name, page in (("blank", blank), ("empty_viewer", empty))}


@pytest.fixture(scope="module")
def playback(tmp_path_factory):
    from cell.simulate import run_simulation

    out = tmp_path_factory.mktemp("playback_run")
    run_simulation("fast", out, max_holes=1, plots=False, progress=False)
    html = out / "playback.html"
    assert html.is_file()
    return html


@pytest.fixture(scope="module")
def rendered(browser, baselines, playback):
    """Screenshot statistics and DOM after loading, for the playback and the two baselines."""
    shots = dict(baselines, playback=_Shot(browser, playback, playback.with_name("playback_shot.png")))
    res = {}
    for name, shot_ in shots.items():
        res[name], res[f"{name}_dom"] = shot_.result()
    return res


def test_playback_has_no_network_sources(playback):
    """Every script and stylesheet is inline: no <script src>/<link href> pointing at http(s)."""
    html = playback.read_text()
    tags = re.findall(r"<(?:script|link|img|iframe)\b[^>]*>", html, flags=re.I)
    remote = [t for t in tags if re.search(r"""(?:src|href)\s*=\s*["']?\s*(?:https?:)?//""", t, flags=re.I)]
    assert tags, "the page should hold at least its inline <script> tags"
    assert remote == []
    assert not re.search(r"""@import\s+(?:url\()?["']?https?:""", html, flags=re.I)


def test_scene_renders_not_blank(rendered):
    blank, empty, page = rendered["blank"], rendered["empty_viewer"], rendered["playback"]
    assert blank["shape"] == empty["shape"] == page["shape"] == (SIZE[1], SIZE[0], 3)
    # the baseline really is blank, so the thresholds below measure the scene, not the browser
    assert blank["colours"] <= 2 and blank["std"] < 1.0 and blank["arm_blue_px"] == 0
    assert page["colours"] >= max(MIN_COLOURS, 50 * blank["colours"])
    assert page["std"] >= blank["std"] + MIN_STD
    # more than the bare viewer: the recorded cell itself was drawn
    assert page["colours"] >= 1.5 * empty["colours"]
    assert page["arm_blue_px"] >= empty["arm_blue_px"] + MIN_ARM_BLUE_PX


def test_animation_controls_exist(rendered):
    dom = rendered["playback_dom"]
    # the controls come from the recording: the bare viewer has an empty Animations folder
    assert 'property-name">play</span>' not in rendered["empty_viewer_dom"]
    # three.js drew into a WebGL canvas in the Meshcat pane
    assert re.search(r'<div id="meshcat-pane"[^>]*>\s*<canvas data-engine="three\.js', dom)
    # dat.GUI: an "Animations" folder whose "default" clip has play / pause / reset and a time slider
    i = dom.find('<li class="title">Animations</li>')
    assert i >= 0, "no Animations folder in the Meshcat controls"
    anim = dom[i:]
    names = re.findall(r'<span class="property-name">([^<]+)</span>', anim)
    assert '<li class="title">default</li>' in anim
    for control in ("play", "pause", "reset", "time", "timeScale"):
        assert control in names, f"animation control {control!r} missing"
    assert re.search(r'<li class="cr number has-slider"><div><span class="property-name">time</span>', anim)
    # the recording has started playing: the time slider has moved off zero
    m = re.search(r'property-name">time</span>.*?class="slider-fg" style="width: ([0-9.]+)%', anim, flags=re.S)
    assert m and float(m.group(1)) > 0.0
