"""drillnormal: surface normals from four laser distances, for robotic drilling and riveting.

The data flow is one way: readings -> normal -> posture -> IK -> joints -> view.
"""

from .errors import CalibrationError, DrillNormalError, FrameNotFound, HeadError, InputError, NotIdentifiable
from .head import PaperParameters, SensorHead, SensorModel, nominal_paper_head
from .surfaces import Cylinder, Plane, Sphere

__version__ = "0.1.0"

__all__ = [
    "CalibrationError",
    "Cylinder",
    "DrillNormalError",
    "FrameNotFound",
    "HeadError",
    "InputError",
    "NotIdentifiable",
    "PaperParameters",
    "Plane",
    "SensorHead",
    "SensorModel",
    "Sphere",
    "__version__",
    "nominal_paper_head",
]
