"""The `coop-manip` console entry point: Ctrl-C during start-up ends the command cleanly.

(An interrupt in the interpreter's own first few tens of milliseconds, before this module
runs, still ends as Python ends it.)

Importing numpy, MuJoCo, numba and the rest takes about half a second, and an interrupt
there would otherwise end in a traceback (or, inside a compiled module's initialisation, in
an ImportError), a SIGTERM in a death by signal. Until the command's own handling is in
place, SIGINT prints one line and exits with status 130 (coop_manip.cli.main.EXIT_INTERRUPTED),
SIGTERM with 143 (EXIT_TERMINATED); nothing has been written yet.
Once the command has returned its status, SIGINT and SIGTERM are ignored while the
interpreter exits.
"""

from __future__ import annotations

import _signal  # the C module: `signal` imports enum first, a window of its own
import gc
import os
import sys

# Commands that simulate or render import MuJoCo; it is imported here, under the handler.
_HEAVY = ("run", "sweep", "render")


def _interrupted(number: int, frame: object) -> None:
    if number == _signal.SIGTERM:
        os.write(2, b"coop-manip: terminated\n")
        os._exit(143)
    os.write(2, b"coop-manip: interrupted\n")
    os._exit(130)


def _import_mujoco(*, rendering: bool) -> None:
    """Import MuJoCo; for a command that does not render, without a GL backend.

    Unless MUJOCO_GL says otherwise, MuJoCo's import loads GLFW, whose library search runs
    Python subprocesses (about 60 ms): an interrupt then ended this process while they still
    wrote to its pipe, and their BrokenPipeError tracebacks came out on its stderr. Commands
    that render choose their backend themselves (`coop_manip.view.render.choose_gl_backend`,
    which reloads MuJoCo's GL context), so MUJOCO_GL is set to `disable` only for the
    import, and left as it was for what runs after."""
    headless = not rendering and "MUJOCO_GL" not in os.environ
    if headless:
        os.environ["MUJOCO_GL"] = "disable"
    try:
        import mujoco  # noqa: F401
    finally:
        if headless:
            del os.environ["MUJOCO_GL"]


def _load_cython_blas() -> None:
    """Load scipy.linalg.cython_blas alone, without the rest of scipy.linalg.

    numba's CPU target, set up at the first call of any kernel (a cached one too), imports
    numba.np.arraymath, which imports scipy.linalg.cython_blas only to learn that a BLAS is
    there (for np.dot and its kin, which no kernel here uses); that import first runs
    scipy/linalg/__init__.py, 0.14-0.19 s of modules a command does not use (SciPy is
    installed for dm-control). The extension module alone takes about 3 ms, and it is the
    module numba's BLAS calls look up at run time, by that name in sys.modules; a later
    `import scipy.linalg` imports the rest as ever. Where anything is unusual (scipy.linalg
    or numba's target already imported, no SciPy, no such file, its load failing) this does
    nothing, and numba imports it as it always did. The command line's process only."""
    import importlib.machinery
    import importlib.util

    name = "scipy.linalg.cython_blas"
    if any(m in sys.modules for m in (name, "scipy.linalg", "numba.np.arraymath")):
        return
    try:
        scipy = importlib.util.find_spec("scipy")  # finds it without importing it
        folders = scipy.submodule_search_locations if scipy is not None else None
        paths = [
            os.path.join(folder, "linalg", "cython_blas" + suffix)
            for folder in folders or ()
            for suffix in importlib.machinery.EXTENSION_SUFFIXES
        ]
        path = next((p for p in paths if os.path.isfile(p)), None)
        if path is None:
            return
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        sys.modules[name] = module
        try:
            spec.loader.exec_module(module)
        except BaseException:
            del sys.modules[name]
            raise
    except Exception:  # numba imports it itself
        return
    sys.meta_path.insert(0, _LinalgFinder())


class _LinalgFinder:
    """Gives scipy.linalg, once imported after `_load_cython_blas`, its `cython_blas`
    attribute (which importing the submodule through the package sets), then leaves."""

    def find_spec(self, name: str, path: object = None, target: object = None) -> object:
        if name != "scipy.linalg":
            return None
        import importlib.machinery

        spec = importlib.machinery.PathFinder.find_spec(name, path)
        if spec is None or spec.loader is None:
            return spec
        execute = spec.loader.exec_module

        def exec_module(module: object) -> None:  # the import itself (not a probe's spec)
            try:
                execute(module)
            finally:
                if self in sys.meta_path:
                    sys.meta_path.remove(self)
            blas = sys.modules.get("scipy.linalg.cython_blas")
            if blas is not None:
                module.cython_blas = blas

        spec.loader.exec_module = exec_module
        return spec


def main() -> int:
    """Import the command line under a start-up SIGINT and SIGTERM handler, then run it."""
    previous = _signal.signal(_signal.SIGINT, _interrupted)
    # SIGTERM keeps the start-up handler until the command installs its own (a command that
    # has none ends on it with 143): restored to the default here, a SIGTERM while the
    # parser was built and the command set up ended the process by signal (-15)
    _signal.signal(_signal.SIGTERM, _interrupted)
    # The imports make some 115 000 objects that live as long as the process, and the
    # collector would go through them again and again: about 160 collections while they are
    # made, then every older generation's, the interpreter's own at exit included (about
    # 0.2 s of a short command). Collection waits for the imports, whose objects are then
    # frozen (gc.freeze: never gone through again; the few hundred of import-time cycles
    # among them stay); a forked worker inherits them frozen. Only at the process's start:
    # a caller that runs `main` in its own process keeps its collector as it is.
    fresh = "coop_manip.cli.main" not in sys.modules  # the process's start (not a caller's)
    collecting = gc.isenabled()
    if fresh:
        gc.disable()
    try:
        if fresh:
            _load_cython_blas()
        from coop_manip.cli import main as cli
        from coop_manip.evaluation import plots  # noqa: F401 - the parser's imports
        from coop_manip.runner import sweep  # noqa: F401
        from coop_manip.view import render  # noqa: F401

        if len(sys.argv) > 1 and sys.argv[1] in _HEAVY:
            _import_mujoco(rendering=sys.argv[1] == "render")
            import numpy  # noqa: F401

            import coop_manip.runner.simulation
            import coop_manip.world.scene  # noqa: F401

    finally:
        _signal.signal(_signal.SIGINT, previous)  # Ctrl-C: KeyboardInterrupt, as below
        if fresh:
            gc.freeze()
            if collecting:
                gc.enable()
    status = None
    try:
        status = cli.main()
    except KeyboardInterrupt:  # one that escaped the command's own handling
        if status is None:
            os.write(2, b"coop-manip: interrupted\n")
            status = 130
    finally:
        # The command has ended and said how: a late Ctrl-C or SIGTERM (the second of two,
        # a storm) while the interpreter shuts down must not turn its status into a
        # traceback or a death by signal.
        _signal.signal(_signal.SIGINT, _signal.SIG_IGN)
        _signal.signal(_signal.SIGTERM, _signal.SIG_IGN)
    return status
