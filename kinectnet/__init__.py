"""The thin front of kinectnet: the command line, the end-to-end runs, their reports."""
import calib  # noqa: F401  (first: it pins the numerical libraries' CPU dispatch, calib.cpu_dispatch)
