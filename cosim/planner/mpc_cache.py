"""Build the eq. 7 solver once per process and its compiled C code once per machine.

The NLP functions (objective, constraints, their derivatives, the Lagrangian Hessian) are generated
as C with CasADi's code generator and compiled with the system C compiler into a shared library in
a cache folder, never in the working directory (no ``jit_tmp*.c`` leftovers). The file name carries
a hash of the problem's source code, the horizon, the solver plugin and the CasADi version, so
sweeps and worker processes reuse one library and a code change recompiles. Compiled into a
temporary name and renamed atomically, so concurrent workers never load half a file.

Cache folder: ``mpc.cache_dir`` if set, else ``$COSIM_CACHE_DIR``, else ``~/.cache/cosim``; a
sub-folder ``mpc``. Without a C compiler the solver falls back to CasADi's virtual machine (slower,
same results) and says so in :attr:`Engine.compile_info`.
"""

from __future__ import annotations

import hashlib
import importlib.machinery
import importlib.util
import inspect
import os
import shutil
import subprocess
import sysconfig
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from cosim.atomic import build_file
from cosim.planner import mpc_problem
from cosim.planner.mpc_problem import Layout, Symbolic, build_symbolic, solver_options, variable_bounds, wrap


@dataclass
class Engine:
    """A ready solver for one horizon and one set of variable bounds."""

    layout: Layout
    symbolic: Symbolic
    step: ca.Function                       # (w0, p) -> w; with duals (w0, p, lam_x0, lam_g0) -> (w, lam_x, lam_g)
    solver_name: str
    compile_info: dict = field(default_factory=dict)

    @property
    def duals(self) -> bool:
        """True if the solver is warm-started with multipliers too (IPOPT; fatrop takes none)."""
        return self.solver_name == "ipopt"

    @property
    def n_g(self) -> int:
        return int(self.symbolic.g.shape[0])


_ENGINES: dict[tuple, Engine] = {}
_SOLVERS: dict[tuple, tuple[ca.Function, Symbolic, dict]] = {}


def cache_root(configured: str = "") -> Path:
    if configured:
        return Path(configured).expanduser() / "mpc"
    env = os.environ.get("COSIM_CACHE_DIR")
    if env:
        return Path(env).expanduser() / "mpc"
    return Path.home() / ".cache" / "cosim" / "mpc"


def problem_key(n: int, solver_name: str) -> str:
    """Hash of everything the generated code depends on."""
    h = hashlib.sha256()
    h.update(inspect.getsource(mpc_problem).encode())
    h.update(inspect.getsource(mpc_problem.brake_distance).encode())   # defined in mpc_schedule
    h.update(f"{n}|{solver_name}|{ca.__version__}".encode())
    return h.hexdigest()[:16]


def _compile(sym: Symbolic, solver_name: str, opts: dict, folder: Path, key: str) -> tuple[Path, float]:
    """Generate and compile the NLP dependencies into ``folder``; return the library and seconds."""
    folder.mkdir(parents=True, exist_ok=True)
    lib = folder / f"mpc_{solver_name}_n{sym.layout.n}_{key}.so"
    if lib.is_file():
        return lib, 0.0
    t0 = time.perf_counter()
    plain = ca.nlpsol("mpc_gen", solver_name, {"x": sym.w, "p": sym.p, "f": sym.f, "g": sym.g}, opts)

    def build(tmp: Path) -> Path:
        name = f"mpc_{key}.c"
        gen = ca.CodeGenerator(name)
        gen.add(ca.Function("nlp", [sym.w, sym.p], [sym.f, sym.g], ["x", "p"], ["f", "g"]))
        for dep in plain.get_function():
            gen.add(plain.get_function(dep))
        gen.generate(str(tmp) + os.sep)
        out = tmp / "lib.so"
        cmd = [compiler(), "-O2", "-fPIC", "-shared", str(tmp / name), "-o", str(out)]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling the MPC failed: {' '.join(cmd)}\n{proc.stderr.strip()}")
        return out

    build_file(lib, build)
    return lib, time.perf_counter() - t0


def compiler() -> str:
    """The system C compiler: ``$CC`` if set and found, else gcc, cc or clang."""
    for name in (os.environ.get("CC", ""), "gcc", "cc", "clang"):
        if name and shutil.which(name):
            return name
    raise RuntimeError("no C compiler found (set CC, or mpc.jit = false)")


def extension(name: str, src: str, cflags: tuple[str, ...], includes: tuple[str, ...] = (), key: tuple[str, ...] = (),
              cache_dir: str = "", what: str = "kernels"):
    """A small CPython extension module ``name`` compiled from the C source ``src`` once per machine into
    the MPC cache folder (:func:`cache_root`; the file name carries a hash of the source, the flags, the
    include folders, ``key`` and the interpreter's extension suffix, so a change recompiles), built
    atomically (:func:`cosim.atomic.build_file`) and loaded; None without a C compiler or the Python
    headers, or if compiling fails (the caller's Python path then runs). The Python headers' folder is
    always on the include path; ``includes`` adds more (numpy's, for example)."""
    include, suffix = sysconfig.get_paths()["include"], sysconfig.get_config_var("EXT_SUFFIX") or ".so"
    incs = (include, *includes)
    digest = hashlib.sha256("\n".join((src, " ".join(cflags), *incs, *key, suffix)).encode()).hexdigest()[:16]
    try:
        folder = cache_root(cache_dir)
        folder.mkdir(parents=True, exist_ok=True)
        lib = folder / f"{name.lstrip('_')}_{digest}{suffix}"
        if not lib.is_file():
            def build(tmp: Path) -> Path:
                (tmp / f"{name}.c").write_text(src)
                cmd = [compiler(), *cflags, *(f"-I{i}" for i in incs), str(tmp / f"{name}.c"), "-o",
                       str(tmp / "lib.so"), "-lm"]
                proc = subprocess.run(cmd, capture_output=True, text=True)
                if proc.returncode != 0:
                    raise RuntimeError(f"compiling the {what} failed: {' '.join(cmd)}\n{proc.stderr}")
                return tmp / "lib.so"
            build_file(lib, build)
        loader = importlib.machinery.ExtensionFileLoader(name, str(lib))
        spec = importlib.util.spec_from_file_location(name, str(lib), loader=loader)
        mod = importlib.util.module_from_spec(spec)
        loader.exec_module(mod)
    except (RuntimeError, OSError, ImportError):
        return None
    return mod


def solver_for(n: int, solver_name: str, jit: bool, tol: float, max_iter: int,
               cache_dir: str = "") -> tuple[ca.Function, Symbolic, dict]:
    """The NLP solver for horizon ``n`` (process-wide memo) and how it was obtained."""
    key = (n, solver_name, jit, tol, max_iter, cache_dir)
    if key in _SOLVERS:
        return _SOLVERS[key]
    t0 = time.perf_counter()
    sym = build_symbolic(n)
    opts = solver_options(solver_name, sym, tol, max_iter)
    info = {"jit": False, "compile_s": 0.0, "library": "", "cached": False}
    solver = None
    if jit:
        try:
            lib, compile_s = _compile(sym, solver_name, opts, cache_root(cache_dir), problem_key(n, solver_name))
            solver = ca.nlpsol("mpc", solver_name, str(lib), opts)
            info.update(jit=True, compile_s=compile_s, library=str(lib), cached=compile_s == 0.0)
        except RuntimeError as exc:            # no compiler: same problem on CasADi's VM
            info["jit_error"] = str(exc).splitlines()[0]
    if solver is None:
        solver = ca.nlpsol("mpc", solver_name, {"x": sym.w, "p": sym.p, "f": sym.f, "g": sym.g}, opts)
    info["build_s"] = time.perf_counter() - t0
    _SOLVERS[key] = (solver, sym, info)
    return _SOLVERS[key]


def engine(n: int, solver_name: str, jit: bool, tol: float, max_iter: int, cache_dir: str,
           vmin_mps: float, vmax_mps: float, decel_mps2: float, accel_mps2: float) -> Engine:
    """A wrapped solver with the variable bounds baked in, shared by every controller of a process."""
    key = (n, solver_name, jit, tol, max_iter, cache_dir, vmin_mps, vmax_mps, decel_mps2, accel_mps2)
    if key not in _ENGINES:
        solver, sym, info = solver_for(n, solver_name, jit, tol, max_iter, cache_dir)
        lbx, ubx = variable_bounds(sym.layout, vmin_mps, vmax_mps, decel_mps2, accel_mps2)
        _ENGINES[key] = Engine(sym.layout, sym, wrap(solver, lbx, ubx, sym, solver_name == "ipopt"),
                               solver_name, dict(info))
    return _ENGINES[key]


def zeros_like_duals(eng: Engine) -> tuple[np.ndarray, np.ndarray]:
    return np.zeros(eng.layout.n_w), np.zeros(eng.n_g)
