"""ChainLink.fmu: the trivial FMU of the master benchmark, ``y = u + 1`` per step.

Built by ``benchmarks/cosim_speed.py`` with pythonfmu into a temporary folder;
its module name (this file's) is unique to it. One ``do_step`` does one
addition, so a chain of N instances measures what a master costs per FMU and
per step, and the per-call cost of ``fmi2DoStep`` / ``fmi2GetReal`` /
``fmi2SetReal`` through pythonfmu.
"""

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real

__all__ = ["ChainLink"]


class ChainLink(Fmi2Slave):
    """One link: output ``y`` [1] = input ``u`` [1] + 1 after every step."""

    author = "crane-cosim"
    description = "Trivial benchmark FMU: y = u + 1 at every communication step"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 1.0
        self.register_variable(
            Real(
                "u",
                causality=Fmi2Causality.input,
                variability=Fmi2Variability.continuous,
                description="input",
            )
        )
        self.register_variable(
            Real(
                "y",
                causality=Fmi2Causality.output,
                variability=Fmi2Variability.continuous,
                initial=Fmi2Initial.exact,
                description="output, u + 1 after each step",
            )
        )

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.y = self.u + 1.0
        return True
