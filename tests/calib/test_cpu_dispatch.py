"""The pinning of the libraries' CPU dispatch, on a staged environment (the variables, which
libraries are loaded, the CPU's flags): each unset variable set, the user's left alone, a loaded
library reported, ``native`` and other CPUs left unpinned; the thread count's variable checked."""
import sys

import pytest

from calib import cpu_dispatch
from calib.errors import SettingError

VARS = ("NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "OPENCV_CPU_DISABLE", "OPENBLAS_NUM_THREADS",
        cpu_dispatch.NATIVE_ENV, cpu_dispatch.THREADS_ENV)


@pytest.fixture
def fresh(monkeypatch):
    """No pinning done yet, none of its variables set, an x86-64 CPU with AVX-512, NumPy and
    OpenCV not loaded (their entries out of sys.modules for the test: the pinning reads only that)."""
    monkeypatch.setattr(cpu_dispatch, "_state", {})
    for v in VARS:
        monkeypatch.setenv(v, "x")       # recorded as unset before, so put back unset after
        monkeypatch.delenv(v)
    monkeypatch.setattr(cpu_dispatch.platform, "machine", lambda: "x86_64")
    monkeypatch.setattr(cpu_dispatch, "cpu_flags", lambda: {"avx2", "fma", "avx512f"})
    for m in ("numpy", "scipy", "cv2"):
        monkeypatch.delitem(sys.modules, m, raising=False)
    return monkeypatch


def test_each_unset_variable_is_set_and_the_users_own_is_left(fresh):
    fresh.setenv("OPENBLAS_CORETYPE", "Zen")
    state = cpu_dispatch.pin_library_dispatch()
    assert state == {"numpy": "pinned", "openblas": "set in the environment", "opencv": "pinned"}
    env = cpu_dispatch.os.environ
    assert env["NPY_DISABLE_CPU_FEATURES"] == "X86_V4 AVX512_ICL AVX512_SPR"
    assert env["OPENBLAS_CORETYPE"] == "Zen"
    assert env["OPENCV_CPU_DISABLE"] == "AVX512F,AVX512-SKX,AVX512-CLX,AVX512-ICL,AVX512-COMMON"
    # idempotent: a second call reports the first's states and changes nothing
    fresh.delenv("NPY_DISABLE_CPU_FEATURES")
    assert cpu_dispatch.pin_library_dispatch() == state and "NPY_DISABLE_CPU_FEATURES" not in env


def test_a_loaded_library_keeps_its_choice_and_a_cpu_without_avx512_leaves_opencv_alone(fresh):
    fresh.setitem(sys.modules, "numpy", sys)          # "loaded": any module object stands in
    fresh.setattr(cpu_dispatch, "cpu_flags", lambda: {"avx2", "fma"})
    state = cpu_dispatch.pin_library_dispatch()
    assert state == {"numpy": "already imported", "openblas": "already imported", "opencv": "pinned"}
    env = cpu_dispatch.os.environ
    assert not {"NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "OPENCV_CPU_DISABLE"} & set(env)
    assert cpu_dispatch.dispatch_report()["env"] == {}


@pytest.mark.parametrize("native, machine", [(" Native ", "x86_64"), ("", "aarch64")])
def test_native_or_another_cpu_pins_nothing(fresh, native, machine):
    fresh.setenv(cpu_dispatch.NATIVE_ENV, native)
    fresh.setattr(cpu_dispatch.platform, "machine", lambda: machine)
    assert not cpu_dispatch.pinned()
    assert cpu_dispatch.pin_library_dispatch() == {"numpy": "native", "openblas": "native", "opencv": "native"}
    assert not {"NPY_DISABLE_CPU_FEATURES", "OPENBLAS_CORETYPE", "OPENCV_CPU_DISABLE"} & set(cpu_dispatch.os.environ)


def test_the_thread_count_reaches_openblas_before_numpy_loads(fresh):
    fresh.setenv(cpu_dispatch.THREADS_ENV, " 3 ")
    assert cpu_dispatch.thread_limit() == 3
    cpu_dispatch.pin_library_dispatch()
    assert cpu_dispatch.os.environ["OPENBLAS_NUM_THREADS"] == "3"


def test_openblas_runs_one_thread_unless_told_otherwise(fresh):
    """Without ``KINECTNET_THREADS`` OpenBLAS gets one thread (its threads spun on the cores the
    project's own work runs on, and its thread count changes a calibration's last bits); the
    user's own ``OPENBLAS_NUM_THREADS`` stands."""
    cpu_dispatch.pin_library_dispatch()
    assert cpu_dispatch.os.environ["OPENBLAS_NUM_THREADS"] == "1"
    fresh.setattr(cpu_dispatch, "_state", {})
    fresh.setenv("OPENBLAS_NUM_THREADS", "4")
    cpu_dispatch.pin_library_dispatch()
    assert cpu_dispatch.os.environ["OPENBLAS_NUM_THREADS"] == "4"


@pytest.mark.parametrize("text", ["0", "-2", "two", "1.5"])
def test_a_thread_count_that_is_not_a_whole_number_from_1_is_refused_naming_the_variable(fresh, text):
    fresh.setenv(cpu_dispatch.THREADS_ENV, text)
    with pytest.raises(SettingError, match=rf"KINECTNET_THREADS: expected a whole number of threads ≥ 1, "
                                           rf"found '{text}'"):
        cpu_dispatch.thread_limit()


def test_no_thread_count_leaves_the_libraries_their_own(fresh):
    assert cpu_dispatch.thread_limit() is None
    fresh.setenv(cpu_dispatch.THREADS_ENV, "  ")
    assert cpu_dispatch.thread_limit() is None


def test_worker_threads_are_the_setting_else_one_on_small_machines(monkeypatch):
    from calib import cpu_dispatch
    monkeypatch.setenv(cpu_dispatch.THREADS_ENV, "3")
    assert cpu_dispatch.worker_threads() == 3
    monkeypatch.delenv(cpu_dispatch.THREADS_ENV)
    for cores, want in ((1, 1), (2, 1), (3, 1), (4, 2), (16, 2), (None, 1)):
        monkeypatch.setattr(cpu_dispatch, "host_cores", lambda c=cores: c)
        assert cpu_dispatch.worker_threads() == want, cores


def test_serial_work_threads_are_the_setting_else_every_core(monkeypatch):
    from calib import cpu_dispatch
    monkeypatch.setenv(cpu_dispatch.THREADS_ENV, "3")
    assert cpu_dispatch.serial_work_threads() == 3
    monkeypatch.delenv(cpu_dispatch.THREADS_ENV)
    for cores, want in ((1, 1), (2, 2), (16, 16), (None, 1)):
        monkeypatch.setattr(cpu_dispatch, "host_cores", lambda c=cores: c)
        assert cpu_dispatch.serial_work_threads() == want, cores


def test_the_host_cores_are_read_once(monkeypatch):
    from calib import cpu_dispatch
    cpu_dispatch.host_cores.cache_clear()
    calls = []
    monkeypatch.setattr(cpu_dispatch.os, "cpu_count", lambda: calls.append(1) or 7)
    try:
        assert [cpu_dispatch.host_cores() for _ in range(3)] == [7, 7, 7] and len(calls) == 1
        monkeypatch.delenv(cpu_dispatch.THREADS_ENV, raising=False)
        assert cpu_dispatch.serial_work_threads() == 7 and len(calls) == 1
    finally:
        cpu_dispatch.host_cores.cache_clear()      # the next call reads the real count again

