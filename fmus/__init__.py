"""FMI 2.0 co-simulation adapters of the crane cores (pythonfmu) and their build.

Modules
-------
_slave                the FMI plumbing shared by all adapters (declarations, state, errors)
_common               declarations shared by several adapters
crane_plant           CranePlant.fmu          (crane_components.plant)
ultrasonic_sensor     UltrasonicSensor.fmu    (crane_components.uss)
path_planner          PathPlanner.fmu         (crane_components.uss + planner)
anti_sway_controller  AntiSwayController.fmu  (crane_components.controller)
build                 ``build_all`` / ``build_fmu``: reproducible FMU archives
interfaces            writes docs/interfaces.md from the declarations
"""

__all__: list[str] = []
