"""C_x, C_e from the case files' choices (pipeline.model.outputs)."""
import numpy as np
import pytest

from pipeline.paper.cases import OUTPUT_CHOICES
from pipeline.model.plant import N_STATES
from pipeline.model.outputs import case_choices, choice_label, output_matrix


def test_every_case_file_choice_has_a_matrix():
    """The case loader accepts exactly cases.OUTPUT_CHOICES; each must name an n x n matrix here."""
    n_areas = 3
    n = N_STATES * n_areas
    for choice in OUTPUT_CHOICES:
        assert output_matrix(choice, n_areas).shape == (n, n), choice
        assert choice_label(choice) == choice
    freq = output_matrix("frequency", n_areas)
    assert np.count_nonzero(freq) == n_areas and all(freq[N_STATES * i, N_STATES * i] == 1 for i in range(n_areas))
    with pytest.raises(ValueError, match="unknown output choice"):
        output_matrix("voltage", n_areas)
    m = np.ones((2, n))
    assert np.array_equal(output_matrix(m, n_areas), m) and choice_label(m) == "matrix"


def test_missing_choices_are_the_identity():
    assert case_choices({}) == ("identity", "identity")
    assert case_choices({"Cx": "frequency"}) == ("frequency", "identity")
