"""What stands in front of the sensors: targets, vehicles, rigs, floor, lamps and materials.

Scenes are plain descriptions (numpy and dataclasses); ``sim`` turns them into renders.
"""
import calib  # noqa: F401  (first: it pins the numerical libraries' CPU dispatch, calib.cpu_dispatch)
