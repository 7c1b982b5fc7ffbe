"""The paper cases' LMI formulations and random linear functionals, shared by the LMI tests."""
import numpy as np

from pipeline.lmi.objectives import Objective


def case_formulation(case, plant):
    """(spec, variant name) of the case file's integrated formulation."""
    from pipeline.synthesis import integrated
    return integrated.case_spec(plant, case), integrated.formulation(case)["variant"]


def random_C(spec, seed):
    rng = np.random.default_rng(seed)
    N = spec.N
    return ([rng.standard_normal((5, 5)) for _ in range(N)], [rng.standard_normal((5, 5)) for _ in range(N)],
            [rng.standard_normal((1, 5)) for _ in range(N)], [rng.standard_normal((5, 3)) for _ in range(N)])


def objective_for(name, spec):
    """``name``, or for "linear" a random linear functional (seed 7)."""
    return Objective.linear(random_C(spec, 7)) if name == "linear" else name
