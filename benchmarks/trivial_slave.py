"""The smallest useful pythonfmu FMU (one input, one output): the baseline for the per-step benchmark."""

from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class TrivialBaseline(Fmi2Slave):
    """y = 2 u."""

    def __init__(self, **kwargs) -> None:
        super().__init__(**kwargs)
        self.u = 0.0
        self.y = 0.0
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time: float, step_size: float) -> bool:
        self.y = 2.0 * self.u
        return True
