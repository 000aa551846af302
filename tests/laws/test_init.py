"""teleop_mj.laws (its __init__): ``jitable`` leaves a law a plain Python function and compiles it into numba code
unchanged, with math.fmod (which numba lacks) as numpy's exact remainder."""

import math

import pytest

from teleop_mj.laws import jitable, numba


@jitable
def _rem(x, y):
    return math.fmod(x, y) + 0.5 * x


def test_a_jitable_law_runs_as_python():
    assert _rem(7.5, 2.0) == math.fmod(7.5, 2.0) + 3.75


@pytest.mark.skipif(numba is None, reason="numba is not installed")
def test_compiled_it_gives_the_same_bits_fmod_included():
    f = numba.njit(lambda x, y: _rem(x, y))
    for x, y in ((7.5, 2.0), (-7.5, 2.0), (7.5, -2.0), (1e-300, 3.0), (10.0, 0.1)):
        assert f(x, y) == _rem(x, y), (x, y)


def test_every_law_module_has_its_test_file_here():
    """Tests mirror the package: teleop_mj/laws/NAME.py is tested by tests/laws/test_NAME.py (its __init__ by
    test_init.py), the law functions called directly."""
    from pathlib import Path

    here = Path(__file__).parent
    laws = Path(__file__).resolve().parents[2] / "teleop_mj" / "laws"
    names = sorted("init" if p.stem == "__init__" else p.stem for p in laws.glob("*.py"))
    assert len(names) > 10
    assert [n for n in names if not (here / f"test_{n}.py").is_file()] == []
