"""Where frames come from: devices, the PyUSB driver, recordings (later issues)."""
