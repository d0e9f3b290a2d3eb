"""The test suite runs with two controller plugins registered: the toy law of
``tests/plugins/toy_law.py`` and the toy law with memory of ``tests/plugins/toy_integrator.py``,
added through ``FURUTA_CONTROLLER_PLUGINS`` the way a third-party package adds one
(docs/architecture.md).  The registry is read once per process, when
``furuta.control.laws`` is first imported, so it is set here, before any test module imports
the package;
every compiled kernel of the suite then carries the toy laws too, and
``tests/test_add_a_controller.py`` and ``tests/test_add_a_stateful_controller.py`` run them
through every engine without compiling anything twice.  The built-in laws keep their codes
(a plugin is appended), so no result changes (``tests/test_golden.py``)."""

import os
import sys
from pathlib import Path

PLUGINS = Path(__file__).parent / "plugins"
TOY = "toy_integrator:ToyIntegrator,toy_law:ToyPump,toy_python:ToyPD"

sys.path.insert(0, str(PLUGINS))
os.environ["FURUTA_CONTROLLER_PLUGINS"] = TOY
# subprocesses started by the tests (python -m furuta ...) see the same registry
os.environ["PYTHONPATH"] = os.pathsep.join(
    p for p in (str(PLUGINS), os.environ.get("PYTHONPATH", "")) if p)

import furuta.control.laws  # noqa: E402,F401  (the registry loads the toy law now)
