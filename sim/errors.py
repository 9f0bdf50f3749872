"""Errors of the simulator."""
from calib.errors import KinectnetError


class NothingInViewError(KinectnetError):
    """A sensor's camera sees no object of the scene at all (wrong pose, empty scene)."""


class RenderRequestError(KinectnetError, ValueError):
    """A render was asked for streams that do not exist or cannot be made together."""


class SlotError(KinectnetError):
    """Slots that let two overlapping sensors project at once, or miss or repeat a sensor."""


class BackendError(KinectnetError):
    """The renderer cannot run as needed (Mitsuba's LLVM variant missing: says what to install; or the GPU
    variant asked for where there is none: says how to render on the CPU)."""


class SceneError(KinectnetError, ValueError):
    """A scene the renderer cannot take (an object of a shape type it does not cast): names the object."""


class TextureTypeError(SceneError, TypeError):
    """An object whose texture is of a type the renderer does not evaluate: names the object and
    the type found. A ``TypeError`` too, as the builtin it replaces."""
