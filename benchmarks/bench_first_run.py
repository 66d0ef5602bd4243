"""The README's first contact, timed: a fresh clone, `make demo`, the dashboard's first
KNOCK IT OFF in a headless Chromium (Debian's), then SIGTERM.

    python benchmarks/bench_first_run.py [--load] [--keep]

Caches are cold (an empty uv cache, a new venv and numba cache in the clone). Printed: the
set-up time, the dashboard's URL and the first alarm in the browser after the command was
typed (target: within 2 minutes), beside the reference, the flight's own time from the
stream's start to the alarm (what no set-up can shorten); the venv's size; and whether the
SIGTERM left a complete recording and printed the summary. ``--load`` runs a CPU-bound
process beside it.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--load", action="store_true", help="a CPU-bound process beside it")
    ap.add_argument("--keep", action="store_true", help="keep the clone")
    args = ap.parse_args()
    from selenium import webdriver
    from selenium.webdriver.chrome.options import Options
    from selenium.webdriver.chrome.service import Service

    work = Path(tempfile.mkdtemp(prefix="lco-first-run-"))
    clone = work / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    env = dict(os.environ, UV_CACHE_DIR=str(work / "uv-cache"))
    load = [subprocess.Popen([sys.executable, "-c", "while True: pass"])] if args.load else []
    t0 = time.monotonic()
    proc = subprocess.Popen(["make", "demo"], cwd=clone, stdout=subprocess.PIPE, text=True,
                            stderr=subprocess.STDOUT, env=env, start_new_session=True)
    lines: list = []

    def read():
        for line in proc.stdout:
            lines.append((time.monotonic() - t0, line.rstrip()))

    threading.Thread(target=read, daemon=True).start()

    def when(pattern, timeout=600):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            hit = next(((t, ln) for t, ln in list(lines) if re.search(pattern, ln)), None)
            if hit:
                return hit
            time.sleep(0.1)
        raise SystemExit(f"no line matching {pattern!r} in {timeout} s:\n"
                         + "\n".join(ln for _, ln in lines[-20:]))

    t_url, url_line = when(r"dashboard: http")
    url = url_line.split("dashboard: ")[1].split()[0]
    t_stream, _ = when(r"^streaming scenario")
    os.environ["SE_OFFLINE"] = "true"
    opts = Options()
    opts.binary_location = shutil.which("chromium") or "/usr/bin/chromium"
    for a in ("--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
              "--disable-background-networking", "--disable-component-update",
              "--disable-sync", "--no-first-run", "--window-size=1920,1080"):
        opts.add_argument(a)
    drv = webdriver.Chrome(service=Service(shutil.which("chromedriver")
                                           or "/usr/bin/chromedriver"), options=opts)
    t_alarm = None
    try:
        drv.get(url)
        end = time.monotonic() + 300
        while time.monotonic() < end:
            els = drv.find_elements("id", "alarm")
            if els and "KNOCK IT OFF" in els[0].text:
                t_alarm = time.monotonic() - t0
                break
            time.sleep(0.2)
    finally:
        drv.quit()
    os.killpg(proc.pid, signal.SIGTERM)
    time.sleep(5)  # the demo winds down: the recording is closed, the summary printed
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    for p in load:
        p.kill()
    text = "\n".join(ln for _, ln in lines)
    rec = re.search(r"^recording: (\S+\.mcap)", text, re.M)
    complete = False
    if rec:
        r = subprocess.run([str(clone / ".venv/bin/lco"), "info", rec.group(1), "--no-stats"],
                           capture_output=True, text=True)
        complete = ": complete" in r.stdout
    t_flight = next((t for t, ln in lines if "lco_onset" in ln), None)
    size = subprocess.run(["du", "-sh", str(clone / ".venv")], capture_output=True,
                          text=True).stdout.split()[0]
    print(f"fresh clone of {ROOT.name}{' with a CPU-bound process beside it' if load else ''}:")
    print(f"  set-up and dashboard up: {t_url:.0f} s (venv {size})")
    if t_alarm is None:
        print("  the browser showed no KNOCK IT OFF in 300 s")
    else:
        print(f"  first KNOCK IT OFF in the browser: {t_alarm:.0f} s after `make demo` "
              f"(target <= 120 s); reference, the flight's own time from the stream's start "
              f"to the alarm: {(t_flight or t_alarm) - t_stream:.0f} s "
              f"({t_alarm / max((t_flight or t_alarm) - t_stream, 1):.1f} x)")
    print(f"  SIGTERM: summary printed {'yes' if 'monitored ' in text else 'NO'}, recording "
          f"complete {'yes' if complete else 'NO'}")
    if not args.keep:
        shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
