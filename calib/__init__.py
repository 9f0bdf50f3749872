"""Sensor models and their estimation from images.

``calib`` imports nothing else of kinectnet: the same types describe the truth that the
simulator renders with and the estimate that calibration returns, so the two compare directly.

Importing it first pins the numerical libraries to one instruction set (``calib.cpu_dispatch``),
before any of them loads: every package of the project imports ``calib`` first. It also points
Dr.Jit at the venv's libLLVM before anything imports Dr.Jit (``calib.libllvm``: a system libLLVM 15
aborts in code generation), and sets glibc's allocator to keep the memory a frame frees for the
next one (``calib.allocator``).
"""
from calib.allocator import keep_freed_memory
from calib.cpu_dispatch import pin_library_dispatch
from calib.libllvm import point_drjit_at_libllvm

pin_library_dispatch()
point_drjit_at_libllvm()
keep_freed_memory()

# after the pinning, on purpose: these load NumPy and OpenCV
from calib.errors import KinectnetError, ModelError, OutputError, RigFileError  # noqa: E402
from calib.camera import CameraModel  # noqa: E402
from calib.kinect import DepthModel, KinectModel  # noqa: E402
from calib.rig import Rig, RigSensor  # noqa: E402
from calib.cpu_dispatch import limit_opencv_threads  # noqa: E402

limit_opencv_threads()

__all__ = [
    "KinectnetError", "ModelError", "OutputError", "RigFileError",
    "CameraModel", "DepthModel", "KinectModel", "Rig", "RigSensor",
]
