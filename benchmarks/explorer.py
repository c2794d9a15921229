"""The explorer's latency from a slider move in the browser to the updated shape; writes docs/benchmarks.md's section.

    python benchmarks/explorer.py [--model runs/demo/model.ckpt] [--moves 30]

Headless chromium (Debian's, through selenium) opens ``hearshape explore``'s page on localhost and
presses the arrow key on the first eigenvalue's slider ``--moves`` times. For each press: the time
until the server has recovered and sent the new shape (the page's message reaches the server, pi and
D run, the mesh goes out), and the server's own share (the recovery alone). Medians.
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", default=str(ROOT / "runs" / "demo" / "model.ckpt"))
    ap.add_argument("--moves", type=int, default=30)
    args = ap.parse_args(argv)
    if not (shutil.which("chromium") and shutil.which("chromedriver")):
        print("skipped: chromium and chromedriver are not installed (apt-get install chromium chromium-driver)", file=sys.stderr)
        return 0
    if not Path(args.model).exists():
        print(f"skipped: {args.model} is missing (run make demo)", file=sys.stderr)
        return 0
    from selenium import webdriver
    from selenium.webdriver.chrome.service import Service
    from selenium.webdriver.common.by import By
    from selenium.webdriver.common.keys import Keys

    from hearshape.explorer import Explorer
    from hearshape.training import load_model

    model = load_model(args.model)
    seeds = {name: np.asarray(ev) for name, ev in model.examples.items()}
    ex = Explorer(model, seeds, out_dir=ROOT / "benchmarks" / "results" / "explored")
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    server = ex.serve("127.0.0.1", port)
    opts = webdriver.ChromeOptions()
    for arg in ("--headless=new", "--no-sandbox", "--disable-dev-shm-usage", "--window-size=1200,900",
                "--enable-unsafe-swiftshader", "--use-angle=swiftshader"):
        opts.add_argument(arg)
    opts.binary_location = shutil.which("chromium")
    d = webdriver.Chrome(service=Service(shutil.which("chromedriver")), options=opts)
    try:
        d.get(f"http://127.0.0.1:{port}/")
        deadline = time.time() + 60
        while len(sliders := d.find_elements(By.CSS_SELECTOR, "[role=slider]")) < 1 + ex.k and time.time() < deadline:
            time.sleep(0.2)
        slider = sliders[1]
        d.execute_script("arguments[0].scrollIntoView(true);", slider)
        slider.click()
        time.sleep(1)
        round_trip, server_side = [], []
        for i in range(args.moves):
            before = ex.verts
            key = Keys.ARROW_RIGHT if i % 2 == 0 else Keys.ARROW_LEFT
            t = time.perf_counter()
            slider.send_keys(key)
            while ex.verts is before and time.perf_counter() - t < 5:
                time.sleep(0.0005)
            round_trip.append(1e3 * (time.perf_counter() - t))
            server_side.append(ex.latency_ms)
            time.sleep(0.1)
    finally:
        d.quit()
        server.stop()
    rt, ss = float(np.median(round_trip)), float(np.median(server_side))
    print(f"slider to updated shape: {rt:.1f} ms (median of {args.moves}); recovery on the server: {ss:.2f} ms")
    lines = [
        BEGIN,
        f"`python benchmarks/explorer.py --moves {args.moves}` on {machine()}; the demo model (V = {model.n_vertices}, "
        f"k = {model.k}), headless chromium on the same machine.",
        "",
        f"From an arrow key on an eigenvalue's slider to the server's new shape, sent: **{rt:.1f} ms** (median of "
        f"{args.moves} moves); of that, recovering the shape (check, pi, D): {ss:.2f} ms. The browser's redraw comes "
        "after and is not timed.",
        END,
    ]
    write_section("\n".join(lines), BEGIN, END, heading="The explorer's latency")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
