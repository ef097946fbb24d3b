"""Screenshot a finished run's Meshcat playback and copy one plot, for the README.

    python docs/screenshot.py RUN_DIR [--out docs/img] [--time SECONDS] [--camera X,Y,Z] [--target X,Y,Z]
                                      [--plot plan_map.png] [--no-closeup]

Writes OUT/playback.png (the whole cell), OUT/playback_closeup.png (the plate, screws
visible) and OUT/<plot> (a copy of RUN_DIR/plots/<plot>, downscaled to <= 1200 px wide).

Why a script: the README images must come from the project itself, and be regenerable from
any run (``make demo``'s full run, or a short ``--max-holes`` one).

How the view is set from outside: the run's ``playback.html`` is never touched. A *copy*
is written next to the output with one extra ``<script>`` before ``</body>``; once the
recording's animation has been loaded it
  * pauses the animation and seeks it to ``--time`` (default: the end of the last logged
    hole, so the screws placed so far are shown with the arm at the plate),
  * moves the camera, exactly as Drake's ``Meshcat.SetCameraPose(camera, target)`` does:
    ``set_property("/Cameras/default/rotated/<object>", "position", [x, z, -y])`` and
    ``set_target([x, z, -y])`` (three.js is Y-up; Meshcat's "rotated" node makes it Z-up),
then headless Chromium renders it offline and saves a PNG. The same camera could be baked
into the recording by calling ``meshcat.SetCameraPose(...)`` before ``StaticHtml()``.
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

CHROMIUM_NAMES = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
# Offline, reproducible headless flags (no network services, no GPU, no profile state).
CHROMIUM_FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                  "--disable-component-update", "--disable-sync", "--no-first-run", "--disable-quic",
                  "--disable-default-apps", "--disable-extensions", "--hide-scrollbars",
                  "--mute-audio")

# From in front of the plate (world -X) and to -Y, raised; looking at a point a little above the
# plate towards the arm base: table, plate, tool and the whole arm in view (checked by eye).
CAMERA_OFFSET_M = (-0.52, -0.64, 0.69)      # camera - plate centre, world frame
TARGET_OFFSET_M = (0.08, 0.0, 0.11)         # look-at point - plate centre
# Close-up of the plate (looking at its centre) where the placed screws (gold) and failed-hole
# marks (red) are visible; in the overview they are only a few pixels.
CLOSEUP_CAMERA_OFFSET_M = (-0.20, -0.21, 0.19)

VIEW_SCRIPT = """
<script>
// screwcell docs/screenshot.py: pause the recording at a chosen time and set the camera.
(function () {
  const cam = %(camera)s, target = %(target)s, t = %(time)s;
  let tries = 0;
  function apply() {
    const a = viewer.animator;
    if (a && a.actions.length > 0 && t !== null) {
      a.pause();
      const tt = Math.min(t, a.duration || t);
      a.seek(tt);
      a.display_progress(tt);
    }
    if (cam !== null) {
      viewer.set_property(["Cameras", "default", "rotated", "<object>"], "position",
                          [cam[0], cam[2], -cam[1]]);
    }
    if (target !== null) viewer.set_camera_target([target[0], target[2], -target[1]]);
    viewer.set_dirty();
    document.title = "screwcell-view-set";
  }
  function poll() {
    tries += 1;
    const a = viewer.animator;
    if ((a && a.actions.length > 0) || tries > 100) apply(); else setTimeout(poll, 50);
  }
  setTimeout(poll, 50);
})();
</script>
"""


def find_chromium() -> str | None:
    """The first Chromium-family browser on PATH (Debian's ``chromium`` in CI)."""
    env = os.environ.get("SCREWCELL_CHROMIUM")
    if env:
        return env if shutil.which(env) else None
    for name in CHROMIUM_NAMES:
        p = shutil.which(name)
        if p:
            return p
    return None


def chromium_command(browser: str, url: str, user_data_dir: str, budget_ms: int, size=(1280, 800)) -> list[str]:
    return [browser, *CHROMIUM_FLAGS, f"--user-data-dir={user_data_dir}",
            f"--virtual-time-budget={int(budget_ms)}", f"--window-size={size[0]},{size[1]}", url]


def screenshot_html(html: Path, png: Path, budget_ms: int = 6000, size=(1280, 800), browser: str | None = None,
                    timeout_s: float = 120.0) -> Path:
    """Render ``html`` offline in headless Chromium and save a PNG (written atomically)."""
    browser = browser or find_chromium()
    if browser is None:
        raise RuntimeError("no chromium binary on PATH (apt-get install chromium)")
    png = Path(png)
    png.parent.mkdir(parents=True, exist_ok=True)
    tmp_png = png.with_name(f".{png.stem}.tmp.png")
    with tempfile.TemporaryDirectory(prefix="screwcell-chromium-") as profile:
        cmd = chromium_command(browser, Path(html).resolve().as_uri(), profile, budget_ms, size)
        cmd.insert(-1, f"--screenshot={tmp_png}")
        subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, timeout=timeout_s)
    if not tmp_png.is_file():
        raise RuntimeError(f"chromium wrote no screenshot for {html}")
    os.replace(tmp_png, png)
    return png


def dump_dom(html: Path, budget_ms: int = 6000, browser: str | None = None, timeout_s: float = 120.0) -> str:
    """The page's DOM after ``budget_ms`` of virtual time (scripts have run)."""
    browser = browser or find_chromium()
    if browser is None:
        raise RuntimeError("no chromium binary on PATH (apt-get install chromium)")
    with tempfile.TemporaryDirectory(prefix="screwcell-chromium-") as profile:
        cmd = chromium_command(browser, Path(html).resolve().as_uri(), profile, budget_ms)
        cmd.insert(-1, "--dump-dom")
        r = subprocess.run(cmd, check=True, capture_output=True, text=True, timeout=timeout_s)
    return r.stdout


def with_view(html_text: str, camera=None, target=None, time_s=None) -> str:
    """A copy of a Meshcat StaticHtml page that pauses at ``time_s`` with the given camera."""
    js = VIEW_SCRIPT % {"camera": json.dumps(list(camera)) if camera is not None else "null",
                        "target": json.dumps(list(target)) if target is not None else "null",
                        "time": json.dumps(float(time_s)) if time_s is not None else "null"}
    i = html_text.rfind("</body>")
    if i < 0:
        raise ValueError("not an HTML page with </body>")
    return html_text[:i] + js + html_text[i:]


def plate_centre_in_world(run_dir: Path):
    """The plate centre in the world, from the run's framed {F} and the panel size (None if unknown)."""
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from cell.scenario import load_scenario, panel_path
    from models.errors import InputError
    from models.panel import load_panel

    try:
        report = json.loads((run_dir / "report.json").read_text())
        X_WF = np.array(report["framing"]["X_WF"], float)
        meta = json.loads((run_dir / "run.json").read_text())
        panel = load_panel(panel_path(load_scenario(meta["scenario"])))
    except (OSError, KeyError, ValueError, TypeError, InputError):
        return None  # an unfinished run or a scenario file that moved: the default view
    p_F = np.array([panel.width_mm / 2e3, panel.height_mm / 2e3, 0.0, 1.0])
    return (X_WF @ p_F)[:3]


def last_hole_time(run_dir: Path):
    """End time (simulated s) of the last hole in the log: arm at the plate, screws placed."""
    t = None
    try:
        with open(run_dir / "log.jsonl") as f:
            for line in f:
                try:
                    rec = json.loads(line)
                except ValueError:
                    continue
                if rec.get("type") == "hole":
                    t = rec.get("timings", {}).get("t_end_s", t)
    except OSError:
        return None
    return t


def optimise_png(src: Path, dst: Path, max_width: int = 1200) -> Path:
    """Copy a plot, downscaled to ``max_width`` and palette-quantised, so it stays small in git."""
    import cv2

    img = cv2.imread(str(src), cv2.IMREAD_COLOR)
    if img is None:
        raise ValueError(f"{src}: not a readable PNG")
    if img.shape[1] > max_width:
        s = max_width / img.shape[1]
        img = cv2.resize(img, (max_width, int(round(img.shape[0] * s))), interpolation=cv2.INTER_AREA)
    dst.parent.mkdir(parents=True, exist_ok=True)
    tmp = dst.with_name(f".{dst.stem}.tmp.png")
    cv2.imwrite(str(tmp), img, [cv2.IMWRITE_PNG_COMPRESSION, 9])
    os.replace(tmp, dst)
    return dst


def parse_xyz(s: str):
    v = [float(x) for x in s.split(",")]
    if len(v) != 3:
        raise argparse.ArgumentTypeError("expected X,Y,Z in metres")
    return v


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--out", type=Path, default=ROOT / "docs" / "img")
    ap.add_argument("--time", type=float, default=None, help="animation time in s (default: end of last hole)")
    ap.add_argument("--camera", type=parse_xyz, default=None, help="camera position in world, m")
    ap.add_argument("--target", type=parse_xyz, default=None, help="look-at point in world, m")
    ap.add_argument("--no-closeup", action="store_true", help="skip playback_closeup.png")
    ap.add_argument("--plot", default="plan_map.png", help="which plots/*.png to copy")
    ap.add_argument("--budget-ms", type=int, default=6000, help="Chromium virtual time budget")
    ap.add_argument("--size", default="1280,800")
    args = ap.parse_args(argv)

    run = args.run_dir
    html = run / "playback.html"
    if not html.is_file():
        print(f"screenshot: {html}: no playback (run without --no-playback)", file=sys.stderr)
        return 2
    c = plate_centre_in_world(run)
    c = list(map(float, c)) if c is not None else [-0.45, 0.0, 0.03]
    target = args.target or [c[i] + TARGET_OFFSET_M[i] for i in range(3)]
    camera = args.camera or [c[i] + CAMERA_OFFSET_M[i] for i in range(3)]
    views = [("playback.png", camera, target)]
    if not args.no_closeup:
        views.append(("playback_closeup.png", [c[i] + CLOSEUP_CAMERA_OFFSET_M[i] for i in range(3)], c))
    t = args.time if args.time is not None else last_hole_time(run)
    size = tuple(int(x) for x in args.size.split(","))

    args.out.mkdir(parents=True, exist_ok=True)
    page = html.read_text()
    with tempfile.TemporaryDirectory(prefix="screwcell-shot-") as d:
        for name, cam, tgt in views:
            view = Path(d) / "playback_view.html"
            view.write_text(with_view(page, cam, tgt, t))
            png = screenshot_html(view, args.out / name, budget_ms=args.budget_ms, size=size)
            print(f"{png}  (t = {t} s, camera {[round(x, 3) for x in cam]}, target {[round(x, 3) for x in tgt]})")
    plot = run / "plots" / args.plot
    if plot.is_file():
        print(optimise_png(plot, args.out / args.plot))
    else:
        print(f"screenshot: {plot}: no such plot, skipped", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
