"""The digital twin: robot dynamics, DSP loop, sensors, Bluetooth link, and exact-structure generators."""

from .controller import Stabilizer, StabilizerParams, design_stabilizer
from .excitation import multisine, prbs
from .experiment import ExperimentConfig, RobotFell, SimulationResult, simulate
from .link import NO_FAULTS, SAMPLE_FAULTS, LinkParams, LinkTruth, transmit
from .robot import MINI_SEGWAY, NXTWAY_GS, ROBOTS, RobotParams, derivatives, get_robot, linearize
from .sensors import SensorParams

__all__ = [
    "ExperimentConfig", "SimulationResult", "RobotFell", "simulate",
    "Stabilizer", "StabilizerParams", "design_stabilizer",
    "prbs", "multisine",
    "LinkParams", "LinkTruth", "NO_FAULTS", "SAMPLE_FAULTS", "transmit",
    "RobotParams", "NXTWAY_GS", "MINI_SEGWAY", "ROBOTS", "get_robot", "derivatives", "linearize",
    "SensorParams",
]
