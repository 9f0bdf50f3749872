"""What stands in front of the sensors: targets, vehicles, rigs, floor, lamps and materials.

Scenes are plain descriptions (numpy and dataclasses); ``sim`` turns them into renders.
"""
