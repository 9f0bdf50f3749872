"""sim.mitsuba_backend: Mitsuba imported and its variant chosen once, from any thread.

The wall-clock emulator renders on several threads at once (one frame producer per stream);
before the import took a lock, a thread that asked for Mitsuba while another was still inside
its first import saw a module without ``set_variant`` and fell back to the scalar variant, which
renders far more slowly (and which the renderer then refuses). Run in a fresh interpreter, so
that the first import is the one raced.
"""
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]

RACE = """
import threading, warnings
warnings.simplefilter("error", RuntimeWarning)      # a fallback warning fails the thread
from sim import mitsuba_backend as mb
start = threading.Barrier(6)
got, errors = [], []
def ask():
    start.wait()
    try:
        mb.mitsuba()
        got.append(mb.variant())
    except Exception as e:
        errors.append(repr(e))
threads = [threading.Thread(target=ask) for _ in range(6)]
[t.start() for t in threads]
[t.join() for t in threads]
print(sorted(set(got)), errors)
"""


def test_six_threads_asking_for_mitsuba_at_once_all_get_the_llvm_variant():
    out = subprocess.run([sys.executable, "-c", RACE], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "['llvm_ad_rgb'] []", out.stdout + out.stderr
