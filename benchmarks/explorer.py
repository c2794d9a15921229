"""The explorer's latency from a slider move in the browser to the updated shape and its colours; writes
docs/benchmarks.md's section and a screenshot of the page.

    python benchmarks/explorer.py [--model runs/demo/model.ckpt ...] [--moves 30]

For each model (the demo's by default; add ``benchmarks/results/coma_like/paper.ckpt`` for the face),
headless chromium (Debian's, through selenium) opens ``hearshape explore``'s page on localhost and
presses the arrow key on the fifth eigenvalue's slider ``--moves`` times. For each press: the time
until the server has sent the update (the page's message reaches the server, pi and D run, the
sensitivity map of that eigenvalue is computed, and the coloured mesh and the spectrum plot go
out), and the recovery's own share. Medians. Then a screenshot of the page:
docs/images/explorer_<model>.png.
"""

from __future__ import annotations

import argparse
import shutil
import socket
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from spectra import ROOT, machine, write_section  # noqa: E402

BEGIN, END = "<!-- explorer:begin -->", "<!-- explorer:end -->"


def measure(path: Path, moves: int, screenshot: Path) -> dict:
    """One model's page: medians of the update and recovery times over ``moves`` key presses, and a screenshot."""
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    from hearshape.explorer import Explorer
    from hearshape.training import load_model

    model = load_model(path)
    seeds = {name: np.asarray(ev) for name, ev in model.examples.items()}
    ex = Explorer(model, seeds, out_dir=ROOT / "benchmarks" / "results" / "explored")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = ex.serve("127.0.0.1", port)
    opts = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1200,800",
                "--enable-unsafe-swiftshader", "--use-angle=swiftshader"):
        opts.add_argument(arg)
    opts.binary_location = shutil.which("chromium")
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        d.get(f"http://127.0.0.1:{port}/")
        deadline = time.time() + 60
        while len(sliders := d.find_elements(By.CSS_SELECTOR, "[role=slider]")) < 1 + ex.k and time.time() < deadline:
            time.sleep(0.2)
        slider = sliders[1 + min(4, ex.k - 1)]  # the fifth eigenvalue's
        d.execute_script("arguments[0].scrollIntoView(true);", slider)
        slider.click()
        time.sleep(1)
        update, recovery = [], []
        for i in range(moves):
            before = ex.drawn
            key = Keys.ARROW_RIGHT if i % 4 < 2 else Keys.ARROW_LEFT
            t = time.perf_counter()
            slider.send_keys(key)
            while ex.drawn == before and time.perf_counter() - t < 5:
                time.sleep(0.0005)
            update.append(1e3 * (time.perf_counter() - t))
            recovery.append(ex.latency_ms)
            time.sleep(0.15)
        for _ in range(4):  # a visible change for the screenshot
            slider.send_keys(Keys.ARROW_RIGHT)
            time.sleep(0.3)
        d.execute_script("window.scrollTo(0, 0);")
        time.sleep(3)
        screenshot.parent.mkdir(parents=True, exist_ok=True)
        d.save_screenshot(str(screenshot))
    finally:
        d.quit()
        server.stop()
    return {"model": model, "update": float(np.median(update)), "recovery": float(np.median(recovery)), "moves": moves}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", nargs="+", default=[str(ROOT / "runs" / "demo" / "model.ckpt")])
    ap.add_argument("--moves", type=int, default=30)
    args = ap.parse_args(argv)
    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        print("skipped: chromium and chromedriver are not installed (apt-get install chromium chromium-driver)", file=sys.stderr)
        return 0
    rows = []
    for m in args.model:
        if not Path(m).exists():
            print(f"skipped: {m} is missing (make demo, or make bench-coma for the face)", file=sys.stderr)
            continue
        shot = ROOT / "docs" / "images" / f"explorer_{'demo' if Path(m).parent.name == 'demo' else Path(m).stem}.png"
        r = measure(Path(m), args.moves, shot)
        r["path"], r["shot"] = m, shot
        print(f"{m}: slider to the updated, coloured shape sent: {r['update']:.1f} ms; recovery {r['recovery']:.2f} ms")
        rows.append(r)
    if not rows:
        return 0
    lines = [BEGIN, f"`python benchmarks/explorer.py --model {' '.join(str(Path(r['path']).relative_to(ROOT)) if Path(r['path']).is_relative_to(ROOT) else r['path'] for r in rows)} "
             f"--moves {args.moves}` on {machine()}; headless chromium on the same machine. From an arrow key on the fifth "
             "eigenvalue's slider to the server's update sent (the new shape coloured by that eigenvalue's sensitivity map, "
             "and the spectrum plot); of that, recovering the shape (check, pi, D). Medians; the browser's redraw comes after "
             "and is not timed.", "", "| model | V | k | slider to update sent, ms | recovery, ms |", "|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {Path(r['path']).relative_to(ROOT) if Path(r['path']).is_relative_to(ROOT) else r['path']} | "
                     f"{r['model'].n_vertices} | {r['model'].k} | {r['update']:.1f} | {r['recovery']:.2f} |")
    lines += [""] + [f"![the explorer on {r['shot'].stem}, coloured by the sensitivity of the fifth eigenvalue](images/{r['shot'].name})"
                     for r in rows] + [END]
    write_section("\n".join(lines), BEGIN, END, heading="The explorer's latency")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
