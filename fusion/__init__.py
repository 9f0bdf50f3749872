"""Images + calibration → one model (later issues)."""
import calib  # noqa: F401  (first: it pins the numerical libraries' CPU dispatch, calib.cpu_dispatch)
