"""Where frames come from: devices, the PyUSB driver, recordings (later issues)."""
import calib  # noqa: F401  (first: it pins the numerical libraries' CPU dispatch, calib.cpu_dispatch)
