"""Key canonicalisation: spelling and order never change a key; values always do."""
import math

from hypothesis import given, strategies as st

from aina_pipe.engine.keys import canonical_json, key_of

scalars = st.one_of(st.none(), st.booleans(), st.integers(-10**12, 10**12),
                    st.floats(allow_nan=False, allow_infinity=False, width=64), st.text(max_size=8))
values = st.recursive(scalars, lambda c: st.one_of(st.lists(c, max_size=4),
                                                   st.dictionaries(st.text(max_size=6), c, max_size=4)), max_leaves=20)


@given(st.dictionaries(st.text(max_size=6), values, max_size=6), st.randoms())
def test_mapping_order_does_not_change_the_key(d, rnd):
    items = list(d.items())
    rnd.shuffle(items)
    assert key_of(dict(items)) == key_of(d)


@given(st.integers(-2**53, 2**53))
def test_int_and_integral_float_spell_the_same(n):
    assert key_of({"p": n}) == key_of({"p": float(n)})


@given(st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=5))
def test_tuples_and_lists_spell_the_same(xs):
    assert key_of({"p": xs}) == key_of({"p": tuple(xs)})
    assert key_of({"p": [xs, {"q": xs}]}) == key_of({"p": ([*xs], {"q": tuple(xs)})})


@given(values, values)
def test_different_values_give_different_keys(a, b):
    if canonical_json(a) != canonical_json(b):
        assert key_of({"p": a}) != key_of({"p": b})


def test_nested_lists_keep_their_order_and_nesting():
    assert key_of({"p": [1, 2]}) != key_of({"p": [2, 1]})
    assert key_of({"p": [[1], 2]}) != key_of({"p": [1, [2]]})


def test_nonfinite_and_numpy_values_are_canonical():
    import numpy as np

    assert key_of({"p": np.float32(0.5), "q": np.arange(3)}) == key_of({"p": 0.5, "q": [0, 1, 2]})
    assert key_of({"p": math.nan}) == key_of({"p": float("nan")})
    assert key_of({"p": math.inf}) != key_of({"p": -math.inf})
    assert key_of({"p": 0.1 + 0.2}) != key_of({"p": 0.3})
