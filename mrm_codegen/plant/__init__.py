"""The simulated reference plant (docs/plant.md), written in the same symbolic source (IR) as the controller."""

from mrm_codegen.plant.layout import PlantStructure
from mrm_codegen.plant.model import build_energy, build_gravity, build_outputs, build_rk4
from mrm_codegen.plant.parameters import plant_param_values
from mrm_codegen.plant.sensors import build_sensors

__all__ = ["PlantStructure", "build_energy", "build_gravity", "build_outputs", "build_rk4", "build_sensors",
           "plant_param_values"]
