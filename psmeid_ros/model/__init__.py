"""Pure numerical core: FEM beam, plant, DP5 integrator, offline simulation.

Its parameters are :class:`psmeid_ros.params.physics.PlantParams`; importing the model
registers its dynamics there (the step checks). No ROS import here (tests check it).
"""

from psmeid_ros.model.plant import Plant, stability_limit
from psmeid_ros.model.simulate import SimResult, simulate, slam_free
from psmeid_ros.model.stepper import Stepper

__all__ = [
    "Plant",
    "SimResult",
    "Stepper",
    "simulate",
    "slam_free",
    "stability_limit",
]
