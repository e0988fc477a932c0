"""The executor does not keep its diagram alive (see planning.system_lifetime)."""

import gc
import weakref

from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from planning.executor import TrajectoryExecutor


def test_a_diagram_with_the_executor_is_freed():
    def build():
        builder = DiagramBuilder()
        ex = builder.AddSystem(TrajectoryExecutor(6))
        builder.ExportInput(ex.GetInputPort("arm_measured_state"), "x")
        builder.ExportOutput(ex.GetOutputPort("arm_desired_state"), "q")
        diagram = builder.Build()
        sim = Simulator(diagram)
        diagram.GetInputPort("x").FixValue(sim.get_mutable_context(), [0.0] * 12)
        sim.AdvanceTo(0.01)
        assert len(diagram.GetOutputPort("q").Eval(sim.get_context())) == 12
        return [weakref.ref(diagram), weakref.ref(ex)]

    refs = build()
    gc.collect()
    assert all(r() is None for r in refs)
