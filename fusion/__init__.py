"""Images + calibration → one model (later issues)."""
