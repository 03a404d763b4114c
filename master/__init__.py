"""crane-cosim master: runs SSP systems of FMI 2.0 co-simulation FMUs with FMPy.

The layers (after libcosim): :mod:`master.system` plain frozen data of a
system; :mod:`master.ssp` reads and validates SSP files into it;
:mod:`master.engine` owns time and steps slaves with an algorithm while
observers record; :mod:`master.cli` wires them for the command line.
"""
