"""Sensor models and their estimation from images.

``calib`` imports nothing else of kinectnet: the same types describe the truth that the
simulator renders with and the estimate that calibration returns, so the two compare directly.
"""
from calib.errors import KinectnetError, ModelError, OutputError, RigFileError
from calib.camera import CameraModel
from calib.kinect import DepthModel, KinectModel
from calib.rig import Rig, RigSensor

__all__ = [
    "KinectnetError", "ModelError", "OutputError", "RigFileError",
    "CameraModel", "DepthModel", "KinectModel", "Rig", "RigSensor",
]
