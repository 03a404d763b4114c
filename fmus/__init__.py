"""FMI co-simulation adapters of the crane cores (pythonfmu, pythonfmu3) and their build.

Modules
-------
_slave                the FMI plumbing shared by all adapters (declarations, state, errors)
_common               declarations shared by several adapters
crane_plant           CranePlant.fmu          (crane_cosim.crane_components.plant)
ultrasonic_sensor     UltrasonicSensor.fmu    (crane_cosim.crane_components.uss)
path_planner          PathPlanner.fmu         (crane_cosim.crane_components.uss + planner)
anti_sway_controller  AntiSwayController.fmu  (crane_cosim.crane_components.controller)
build                 ``build_all`` / ``build_fmu``: reproducible FMU archives
build3                ``build_fmu3``: the same adapters as FMI 3.0 FMUs (``build_all(fmi=3)``)
_fmi3_compat          pythonfmu's names on top of pythonfmu3 (bundled in the FMI 3.0 FMUs only)
interfaces            writes docs/interfaces.md from the declarations
"""

__all__: list[str] = []
