"""The synthetic Kinect: scene + sensor model → IR, raw depth and RGB, with exact truth."""
import calib  # noqa: F401  (first: it pins the numerical libraries' CPU dispatch, calib.cpu_dispatch)
