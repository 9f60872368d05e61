"""The runners of gustctrl.runners: one interface, the same results here and in workers."""

import itertools

import pytest

from gustctrl.runners import InProcessRunner, ProcessPoolRunner, materialised


def _squares(n):
    for i in range(n):
        yield i * i


def test_in_process_runner_is_lazy_and_streams_generator_results():
    calls = []

    def fn(x):
        calls.append(x)
        return x + 1

    out = InProcessRunner().map(fn, [("a", (1,)), ("b", (2,))])
    assert calls == []  # nothing runs before it is asked for
    assert next(out) == ("a", 2) and calls == [1]
    assert list(out) == [("b", 3)]
    ((key, gen),) = InProcessRunner().map(_squares, [("k", (3,))])
    assert key == "k" and list(itertools.islice(gen, 2)) == [0, 1]
    assert materialised(_squares, 4) == [0, 1, 4, 9] and materialised(abs, -2) == 2


@pytest.mark.slow
def test_process_pool_runner_gives_what_the_in_process_one_gives():
    items = [(k, (k,)) for k in range(5)]
    pool = ProcessPoolRunner(2)
    assert not pool.started
    try:
        got = dict(pool.map(_squares, items))
        assert pool.started
    finally:
        pool.close()
    assert not pool.started
    assert got == {k: list(v) for k, v in InProcessRunner().map(_squares, items)}
