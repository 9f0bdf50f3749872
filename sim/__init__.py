"""The synthetic Kinect: scene + sensor model → IR, raw depth and RGB, with exact truth."""
