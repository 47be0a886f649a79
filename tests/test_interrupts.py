"""A Ctrl-C during code that swallows BaseException (trimesh's optional imports) is held
and raised once that code is done, not lost."""

import os
import signal
import threading

import pytest

from semgrasp_env._interrupts import deferred_interrupt


@pytest.fixture(autouse=True)
def _python_sigint_handler():
    """Each test starts and ends with Python's own SIGINT handler, whatever ran before."""
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    yield
    signal.signal(signal.SIGINT, previous)


def _swallowing_import():
    """What trimesh's optional imports do: catch everything, keep going."""
    try:
        os.kill(os.getpid(), signal.SIGINT)
        threading.Event().wait(0.05)  # the handler runs here
    except BaseException:  # the behaviour under test: catch everything
        return "swallowed"
    return "done"


def test_without_the_guard_the_interrupt_is_lost():
    assert _swallowing_import() == "swallowed"


def test_the_guard_raises_the_interrupt_after_the_block():
    ran = []
    with pytest.raises(KeyboardInterrupt):
        with deferred_interrupt():
            ran.append(_swallowing_import())
    assert ran == ["done"]
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_a_block_that_fails_after_the_interrupt_ends_in_the_interrupt():
    """A Ctrl-C swallowed by an import that then fails (trimesh's half-import raised a
    TypeError) is what the user sees, not the TypeError."""
    with pytest.raises(KeyboardInterrupt) as caught:
        with deferred_interrupt():
            _swallowing_import()
            raise TypeError("unsupported operand type(s) for |")
    assert isinstance(caught.value.__context__, TypeError)
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler


def test_the_guard_is_silent_without_an_interrupt_and_leaves_other_handlers_alone():
    with deferred_interrupt():
        pass
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        with deferred_interrupt():  # a worker ignoring SIGINT keeps ignoring it
            assert signal.getsignal(signal.SIGINT) is signal.SIG_IGN
            os.kill(os.getpid(), signal.SIGINT)
    finally:
        signal.signal(signal.SIGINT, previous)


def test_the_objects_package_imports_its_modules_under_the_guard(monkeypatch):
    import importlib

    import semgrasp_env.objects as objects

    real = importlib.import_module

    def import_module(name):
        _swallowing_import()  # a Ctrl-C lands while trimesh imports
        return real(name)

    monkeypatch.setattr(objects.importlib, "import_module", import_module)
    with pytest.raises(KeyboardInterrupt):
        objects.__getattr__("read_mesh")
