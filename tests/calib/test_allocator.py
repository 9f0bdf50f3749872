"""calib.allocator: glibc set, on importing calib, to keep the memory a frame frees for the next
frames — measured as page faults of a frame's allocations, on the main thread and another."""
import json
import os
import platform
import subprocess
import sys
import textwrap

import pytest

pytestmark = pytest.mark.skipif(platform.libc_ver()[0] != "glibc", reason="glibc's allocator only")

#: A frame's allocations after warm-up touch memory the process already has: at most this many
#: page faults a frame (measured 0 on both threads; 1 900–4 500 a frame with glibc's own thresholds).
MAX_FAULTS_PER_FRAME = 50

_FRAMES = textwrap.dedent("""
    import json, resource, sys, threading
    import calib
    import numpy as np
    from calib.allocator import allocator_report

    def frame():
        # a frame's arrays: images of 1.2-3.7 MB made and freed by the dozen, in no set order
        a = [np.ones((480, 640), np.float32) for _ in range(6)]
        b, c = np.ones((480, 640, 3), np.float32), np.ones((480, 737))
        del a[::2]
        d = [x * 2 for x in a]
        del b
        return len(d) + c.size + np.ones((488, 640), np.uint16).size

    def faults(out):
        for _ in range(5):
            frame()
        f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
        for _ in range(50):
            frame()
        out.append((resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0) / 50)

    out = []
    faults(out)
    t = threading.Thread(target=faults, args=(out,))
    t.start()
    t.join()
    print(json.dumps({"report": allocator_report(), "main": out[0], "thread": out[1]}))
""")


def _run(**env):
    full = {k: v for k, v in os.environ.items()
            if not k.startswith("MALLOC_") and k not in ("GLIBC_TUNABLES", "KINECTNET_ALLOCATOR")}
    full.update(env)
    done = subprocess.run([sys.executable, "-c", _FRAMES], env=full, capture_output=True, text=True, timeout=120,
                          cwd=os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__)))))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_frames_allocations_find_the_memory_the_last_frame_freed():
    got = _run()
    assert got["report"].startswith("glibc ") and "freed memory kept (mmap threshold 32 MiB, trim threshold 128 MiB)" \
        in got["report"], got["report"]
    assert got["main"] <= MAX_FAULTS_PER_FRAME and got["thread"] <= MAX_FAULTS_PER_FRAME, got


def test_kinectnets_variable_leaves_glibcs_defaults():
    got = _run(KINECTNET_ALLOCATOR="libc")
    assert got["report"].endswith(": its own (KINECTNET_ALLOCATOR=libc)"), got["report"]


def test_glibcs_own_settings_are_left_as_the_user_set_them():
    got = _run(MALLOC_TOP_PAD_="131072")
    assert got["report"].endswith(", as MALLOC_TOP_PAD_ set it"), got["report"]
    got = _run(GLIBC_TUNABLES="glibc.malloc.trim_threshold=1000000")
    assert got["report"].endswith(", as GLIBC_TUNABLES set it"), got["report"]
