"""Pure numerical core: parameters, FEM beam, plant, DP5 integrator, offline simulation.

No ROS import here (tests check it).
"""

from psmeid_ros.model.params import DAMPER_TYPES, PlantParams
from psmeid_ros.model.plant import Plant, stability_limit
from psmeid_ros.model.simulate import SimResult, simulate, slam_free
from psmeid_ros.model.stepper import Stepper

__all__ = [
    "DAMPER_TYPES",
    "Plant",
    "PlantParams",
    "SimResult",
    "Stepper",
    "simulate",
    "slam_free",
    "stability_limit",
]
