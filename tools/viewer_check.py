#!/usr/bin/env python3
"""What a user sees of a wmra recording in the real Rerun viewer, measured on screenshots.

    python3 tools/viewer_check.py RUN.rrd --out DIR [--window 1600x900] [--timeout 120]

Renders RUN.rrd with its own default blueprint in the viewer of `rerun-sdk==0.36.3`, headless
(`rerun --headless`: an offscreen window on the GPU or, here, Mesa's software Vulkan, lavapipe;
no X server needed), at the recording's last step (a loaded recording opens at its end), and
saves the whole window and every view on its own (`ViewerClient.save_screenshot(view_id)`).
It renders the 3D view three times from the same blueprint: the full recording, the arm alone
(every other `/world/...` entity but the track dropped with `rerun rrd filter`), and the
track alone. Then:

- arm pixels: those where the arm-alone image differs from the track-alone one (less their
  one-pixel anti-aliased rim);
- survival: the share of arm pixels that look the same in the full scene (not hidden or
  tinted by the chair, the workspace clouds, a label, ...);
- arm height: the rows the arm covers, as a share of the 3D view's height;
- legend share, per time-series view: the largest legend box (the viewer's legend fill,
  grey 33, after removing lines thinner than 5 px) as a share of the view's area.

Prints one JSON object (the figures and the image paths) and exits 1 when a figure is out of
its bound (`--min-survival`, `--min-arm-height`, `--max-legend`), naming it and the bound; 2
when the viewer cannot render (with its log). View ids and entity paths are read from the
recording (`rerun rrd print -vvv`), so any blueprint, ours or an older one, is measured the
same way.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections import deque
from pathlib import Path

import numpy as np
from PIL import Image

ARM_PREFIX = "/world/arm"
KEEP = "/world/track"
# The viewer's legend fill on the dark theme (measured: RGB 33, 33, 33).
LEGEND_FILL = 33
# Per-pixel difference (sum over RGB) above which two renders differ.
DIFF = 40


def fail(code: int, msg: str) -> None:
    print(msg, file=sys.stderr)
    sys.exit(code)


def rerun_cli() -> str:
    exe = shutil.which("rerun")
    if exe is None:
        fail(2, "the Rerun CLI is not on the PATH: pip install rerun-sdk==0.36.3")
    return exe


def rrd_print(rrd: Path) -> str:
    out = subprocess.run(
        [rerun_cli(), "rrd", "print", "-vvv", str(rrd)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    if out.returncode != 0:
        fail(2, f"rerun rrd print {rrd} failed: {out.stderr[-2000:]}")
    return out.stdout


def views_and_entities(text: str) -> tuple[list[dict], list[str]]:
    """The blueprint's views (id, class, name) and the recording's entity paths."""
    views: dict[str, dict] = {}
    entities: set[str] = set()
    for chunk in text.split("\nChunk(")[1:]:
        head = chunk.split("\n", 1)[0]
        m = re.search(r" - (/\S*) - ", head + " ")
        if not m:
            continue
        path = m.group(1)
        v = re.fullmatch(r"/view/([0-9a-f-]{36})", path)
        if v:
            for line in chunk.splitlines():
                if "ViewBlueprint:class_identifier" in line and "component:" in line:
                    header = line
                if line.lstrip("│ ").startswith("row_"):
                    cells = [c.strip(" │") for c in line.split("┆")]
                    names = [c.strip(" │") for c in header.split("┆")]
                    row = dict(zip(names, cells))
                    cls = row.get("component: ViewBlueprint:class_identifier", "")
                    name = row.get("component: ViewBlueprint:display_name", "")
                    views[v.group(1)] = {
                        "id": v.group(1),
                        "class": cls.strip("[]"),
                        "name": name.strip("[]"),
                    }
                    break
        elif not re.match(r"/(view|container|viewport|time_panel|blueprint_panel|selection_panel)\b", path):
            entities.add(path)
    return list(views.values()), sorted(entities)


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Viewer:
    """A headless viewer showing one file, on its own port; stopped on exit."""

    def __init__(self, rrd: Path, window: str, log: Path, timeout: float):
        self.port = free_port()
        self.log = log
        self.timeout = timeout
        self.proc = subprocess.Popen(
            [rerun_cli(), "--headless", "--port", str(self.port), "--window-size", window, str(rrd)],
            stdout=open(log, "w"),
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        deadline = time.monotonic() + timeout
        while True:
            if self.proc.poll() is not None:
                fail(2, f"the viewer exited ({self.proc.returncode}) before listening:\n{log.read_text()[-3000:]}")
            try:
                with socket.create_connection(("127.0.0.1", self.port), timeout=0.5):
                    break
            except OSError:
                pass
            if time.monotonic() > deadline:
                self.close()
                fail(2, f"the viewer did not listen on port {self.port} within {timeout:.0f} s:\n{log.read_text()[-3000:]}")
            time.sleep(0.2)
        from rerun.experimental import ViewerClient

        self.client = ViewerClient.connect(f"rerun+http://127.0.0.1:{self.port}/proxy")
        self.loaded()

    def request(self, path: Path, view: str | None) -> None:
        """Ask for a screenshot, the call itself bounded (it can block on a busy viewer)."""
        import threading

        t = threading.Thread(target=self.client.save_screenshot, args=(str(path), view), daemon=True)
        t.start()
        t.join(self.timeout)
        if t.is_alive():
            fail(2, f"the viewer did not take the screenshot request for {view or 'the window'} within {self.timeout:.0f} s")

    def loaded(self) -> None:
        """Wait until the window's frame is still (the file and its blueprint loaded): a view
        screenshot asked for before that is dropped by the viewer."""
        self.settled(self.log.with_suffix(".window.png"))

    def shot(self, path: Path, view: str | None = None) -> np.ndarray:
        """One screenshot: the viewer writes the file after the call returns."""
        path.unlink(missing_ok=True)
        self.request(path, view)
        deadline = time.monotonic() + self.timeout
        # A request that comes before the file (its blueprint) is loaded is dropped by the
        # viewer ("View ... not found for screenshot"): ask again every few seconds.
        again = time.monotonic() + 3.0
        while True:
            if time.monotonic() > again:
                self.request(path, view)
                again = time.monotonic() + 3.0
            try:
                with Image.open(path) as im:
                    return np.asarray(im.convert("RGB"), dtype=np.int16)
            except (FileNotFoundError, OSError, SyntaxError):
                pass
            if self.proc.poll() is not None:
                fail(2, f"the viewer exited ({self.proc.returncode}):\n{self.log.read_text()[-3000:]}")
            if time.monotonic() > deadline:
                fail(2, f"no screenshot of {view or 'the window'} at {path} within {self.timeout:.0f} s")
            time.sleep(0.1)

    def settled(self, path: Path, view: str | None = None) -> np.ndarray:
        """A screenshot once two in a row are the same (the file loaded, the frame still)."""
        deadline = time.monotonic() + self.timeout
        last = None
        while True:
            img = self.shot(path, view)
            if last is not None and last.shape == img.shape and np.array_equal(last, img):
                return img
            if time.monotonic() > deadline:
                fail(2, f"the viewer's frame of {view or 'the window'} did not settle within {self.timeout:.0f} s")
            last = img
            time.sleep(1.0)

    def close(self) -> None:
        if self.proc.poll() is None:
            os.killpg(self.proc.pid, signal.SIGTERM)
            try:
                self.proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(timeout=10)

    def __enter__(self) -> Viewer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def differs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    return np.abs(a - b).sum(axis=2) > DIFF


def erode(mask: np.ndarray, r: int) -> np.ndarray:
    out = mask.copy()
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out &= np.roll(np.roll(mask, dy, axis=0), dx, axis=1)
    return out


def legend_share(img: np.ndarray) -> tuple[float, list[int]]:
    """Largest legend box (bounding box of a blob of the legend fill) / image area."""
    fill = (np.abs(img - LEGEND_FILL).max(axis=2) <= 3)
    core = erode(fill, 2)
    h, w = core.shape
    seen = np.zeros_like(core)
    best, best_box = 0, [0, 0, 0, 0]
    ys, xs = np.nonzero(core)
    for y0, x0 in zip(ys, xs):
        if seen[y0, x0]:
            continue
        q = deque([(y0, x0)])
        seen[y0, x0] = True
        y_lo, y_hi, x_lo, x_hi = y0, y0, x0, x0
        while q:
            y, x = q.popleft()
            y_lo, y_hi, x_lo, x_hi = min(y_lo, y), max(y_hi, y), min(x_lo, x), max(x_hi, x)
            for ny, nx in ((y + 1, x), (y - 1, x), (y, x + 1), (y, x - 1)):
                if 0 <= ny < h and 0 <= nx < w and core[ny, nx] and not seen[ny, nx]:
                    seen[ny, nx] = True
                    q.append((ny, nx))
        # Grow back by the erosion radius.
        area = (y_hi - y_lo + 5) * (x_hi - x_lo + 5)
        if area > best:
            best, best_box = area, [int(x_lo) - 2, int(y_lo) - 2, int(x_hi) + 2, int(y_hi) + 2]
    return best / float(h * w), best_box


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("rrd", type=Path)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--window", default="1600x900")
    ap.add_argument("--timeout", type=float, default=120.0, help="bound of each wait on the viewer, s")
    ap.add_argument("--min-survival", type=float, default=0.95)
    ap.add_argument("--min-arm-height", type=float, default=0.2)
    ap.add_argument("--max-legend", type=float, default=0.15)
    args = ap.parse_args()
    out: Path = args.out
    out.mkdir(parents=True, exist_ok=True)

    views, entities = views_and_entities(rrd_print(args.rrd))
    scene = [v for v in views if v["class"] == "3D"]
    plots = [v for v in views if v["class"] == "TimeSeries"]
    if len(scene) != 1:
        fail(1, f"expected one 3D view in the blueprint, found {scene}")
    scene_id = scene[0]["id"]
    world = [e for e in entities if e.startswith("/world/")]
    # Both reference renders keep the track: a view with nothing in it never answers a
    # screenshot request. It is drawn in all three renders, so it cancels out.
    others = [e for e in world if not e.startswith(ARM_PREFIX) and e != KEEP]
    if not any(e.startswith(ARM_PREFIX) for e in world):
        fail(1, f"no {ARM_PREFIX} entity in {args.rrd}")

    def filtered(name: str, drop: list[str]) -> Path:
        dst = out / name
        cmd = [rerun_cli(), "rrd", "filter", str(args.rrd), "-o", str(dst)]
        for e in drop:
            cmd += ["--drop-entity", e]
        r = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        if r.returncode != 0:
            fail(2, f"rerun rrd filter failed: {r.stderr[-2000:]}")
        return dst

    alone_rrd = filtered("arm_alone.rrd", others)
    empty_rrd = filtered("empty.rrd", [e for e in world if e != KEEP])

    images: dict[str, str] = {}
    with Viewer(args.rrd, args.window, out / "viewer_full.log", args.timeout) as v:
        full = v.settled(out / "scene_full.png", scene_id)
        window = out / "window.png"
        v.settled(window)
        images["window"] = str(window)
        legends = {}
        for p in plots:
            img_path = out / f"plot_{re.sub(r'[^A-Za-z0-9]+', '_', p['name']).strip('_')}.png"
            img = v.shot(img_path, p["id"])
            share, box = legend_share(img)
            legends[p["name"]] = {"share": round(share, 4), "box": box, "image": str(img_path)}
    with Viewer(alone_rrd, args.window, out / "viewer_alone.log", args.timeout) as v:
        alone = v.settled(out / "scene_arm_alone.png", scene_id)
    with Viewer(empty_rrd, args.window, out / "viewer_empty.log", args.timeout) as v:
        empty = v.settled(out / "scene_empty.png", scene_id)

    notes = []
    if not (full.shape == alone.shape == empty.shape):
        # A layout whose side panels follow their content (the selection panel open) gives
        # the 3D view another width per file: compare the common top-left part.
        notes.append(f"the 3D view changed size between renders: {full.shape}, {alone.shape}, {empty.shape}")
        h = min(full.shape[0], alone.shape[0], empty.shape[0])
        w = min(full.shape[1], alone.shape[1], empty.shape[1])
        full, alone, empty = full[:h, :w], alone[:h, :w], empty[:h, :w]
    # The arm's silhouette, less its one-pixel rim: anti-aliased edge pixels blend with what
    # lies behind the arm (the background alone, the chair in the scene) and would count as
    # hidden though nothing covers them.
    arm = erode(differs(alone, empty), 1)
    arm_pixels = int(arm.sum())
    kept = arm & ~differs(full, alone)
    survival = float(kept.sum()) / arm_pixels if arm_pixels else 0.0
    rows = np.nonzero(arm.sum(axis=1) >= 2)[0]
    arm_height = float(rows[-1] - rows[0] + 1) / arm.shape[0] if len(rows) else 0.0
    # The arm's pixels in red where hidden, green where seen, over the full render.
    overlay = full.astype(np.uint8).copy()
    overlay[arm & ~kept] = [255, 0, 0]
    overlay[kept] = [0, 255, 0]
    Image.fromarray(overlay).save(out / "scene_arm_mask.png")

    report = {
        "rrd": str(args.rrd),
        "notes": notes,
        "view_size": [int(full.shape[1]), int(full.shape[0])],
        "arm_pixels": arm_pixels,
        "arm_survival": round(survival, 4),
        "arm_height_share": round(arm_height, 4),
        "legend_share": legends,
        "max_legend_share": max((l["share"] for l in legends.values()), default=0.0),
        "images": {
            **images,
            "scene_full": str(out / "scene_full.png"),
            "scene_arm_alone": str(out / "scene_arm_alone.png"),
            "scene_empty": str(out / "scene_empty.png"),
            "scene_arm_mask": str(out / "scene_arm_mask.png"),
        },
    }
    print(json.dumps(report, indent=2))
    problems = []
    if arm_pixels == 0:
        problems.append("the arm alone draws no pixel in the 3D view")
    if survival < args.min_survival:
        problems.append(f"arm survival {survival:.3f} < {args.min_survival} (arm hidden or tinted in the full scene)")
    if arm_height < args.min_arm_height:
        problems.append(f"arm height share {arm_height:.3f} < {args.min_arm_height} of the 3D view")
    for name, l in legends.items():
        if l["share"] > args.max_legend:
            problems.append(f"legend of {name!r} covers {l['share']:.3f} > {args.max_legend} of the plot")
    if not plots:
        problems.append("no time-series view in the blueprint")
    if problems:
        fail(1, "viewer check failed:\n  " + "\n  ".join(problems))


if __name__ == "__main__":
    main()
