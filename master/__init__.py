"""crane-cosim master: runs SSP systems of FMI 2.0 co-simulation FMUs with FMPy.

The layers (after libcosim): :mod:`crane_cosim.master.system` plain frozen data of a
system; :mod:`crane_cosim.master.ssp` reads and validates SSP files into it;
:mod:`crane_cosim.master.engine` owns time and steps slaves with an algorithm while
observers record; :mod:`crane_cosim.app.cli` wires them for the command line.
"""
