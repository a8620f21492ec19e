"""How the package runs: the GIL is released during a fit, Ctrl-C interrupts one, models pickle,
the example script works end to end."""

from __future__ import annotations

import os
import pickle
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

import asvm

HERE = Path(__file__).resolve().parent


def test_pickle_keeps_bytes_and_report(model2d):
    again = pickle.loads(pickle.dumps(model2d))
    assert again == model2d and again.report == model2d.report and again.labels == model2d.labels


def test_fit_releases_the_gil(small3d):
    X, V, labels, demo = small3d
    ticks = []
    stop = threading.Event()

    def ticker():
        while not stop.is_set():
            ticks.append(1)
            time.sleep(0.001)

    t = threading.Thread(target=ticker)
    t.start()
    try:
        n0 = len(ticks)
        asvm.fit(X, V, labels, demo=demo, sigma=1.0)
        during = len(ticks) - n0
    finally:
        stop.set()
        t.join()
    # A fit holding the GIL would starve the ticker to the interpreter's switch interval (5 ms);
    # with the GIL released it runs freely. The fit takes well over 0.1 s, so it ticks > 20 times.
    assert during > 20


# Python's own SIGINT handler, installed here: an interpreter started from a shell's background job
# (`cmd &` without job control, as CI runners do) inherits SIGINT ignored and keeps ignoring it,
# so Ctrl-C could not be tested there (seen: the fit ran to its end).
SCRIPT = r"""
import signal, sys, asvm
signal.signal(signal.SIGINT, signal.default_int_handler)
X, V, labels, demo = asvm.datasets.example("curved-2d", demos=10, samples=200)
print("fitting", flush=True)
asvm.fit(X, V, labels, demo=demo, sigma=0.3, solver="working-set", progress=lambda l, m: print("progress", l, m, flush=True))
print("FIT DONE", flush=True)
"""


@pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")
def test_ctrl_c_interrupts_a_fit():
    p = subprocess.Popen([sys.executable, "-c", SCRIPT], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        line = p.stdout.readline()
        assert line.strip() == "fitting"
        # Wait for training to be under way (a progress message), then interrupt.
        assert p.stdout.readline().startswith("progress")
        p.send_signal(signal.SIGINT)
        out, err = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert "FIT DONE" not in out
    assert "KeyboardInterrupt" in err
    assert p.returncode != 0


def test_example_script(tmp, cli):
    env = dict(os.environ, MPLBACKEND="Agg")
    r = subprocess.run([sys.executable, str(HERE.parent / "examples" / "fit_and_plot.py"), "-o", str(tmp)],
                       capture_output=True, text=True, env=env, timeout=600)
    assert r.returncode == 0, r.stderr
    assert (tmp / "curved-2d.asvm").stat().st_size > 0
    png = (tmp / "flow.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000
    shown = cli("inspect", tmp / "curved-2d.asvm").stdout
    assert "4 classes" in shown
