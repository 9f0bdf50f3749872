"""The thin front of kinectnet: the command line, the end-to-end runs, their reports."""
