"""The studies' own arithmetic against hand-worked values (the studies themselves run outside the suite)."""

import math

import pytest

from studies.imperfect_paired import conditions, paired


def test_paired_difference_and_its_standard_error_by_hand():
    # d = (1, 2, 3): mean 2, sample std 1, standard error 1 / sqrt(3)
    mean, se = paired([1.5, 2.0, 3.25], [0.5, 0.0, 0.25])
    assert mean == pytest.approx(2.0) and se == pytest.approx(1 / math.sqrt(3))
    with pytest.raises(ValueError, match="at least 2"):
        paired([1.0], [0.0])


def test_conditions_name_the_errors_in_their_units():
    assert conditions([0.005], [10.0]) == [
        ("5 mm", {"position_error_std_m": 0.005}),
        ("10 deg", {"phase_error_std_rad": math.radians(10.0)}),
    ]


def test_the_index_lists_every_study_and_each_names_its_command():
    from pathlib import Path

    import studies

    folder = Path(studies.__file__).parent
    files = {p.stem for p in folder.glob("*.py") if p.stem != "__init__"}
    lines = studies.__doc__.splitlines()  # the table's rows lie between its second and third rule
    rules = [i for i, line in enumerate(lines) if line.startswith("====")]
    listed = {line.split()[0] for line in lines[rules[1] + 1 : rules[2]]}
    assert listed == files
    for name in files:
        text = (folder / f"{name}.py").read_text()
        assert f"studies/{name}.py" in text.split('"""')[1], f"{name}: its docstring gives no run command"
