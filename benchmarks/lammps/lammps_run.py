"""Drive LAMMPS (PyPI ``lammps[mpi]`` wheel) on the granular-dos packing problem.

Benchmark-only: nothing in ``invert/`` or ``simulate/`` imports this. Given the
sphere centres of a placement, it writes LAMMPS data files and input scripts
for the same protocol as ``simulate.packing.settle`` — damped MD deposition with
softened contacts, then conservative FIRE minimisations at moduli raised level
by level to the true ones — runs each stage through the wheel's ``lmp``
executable (under the wheel's ``mpirun`` for several ranks) and reads back the
final positions and LAMMPS's own loop timings.

Force field (the paper's Eq. 19 in the standard form of docs/conventions.md,
F = (4/3) E* √R* δ^{3/2}): ``pair_style granular`` with ``hertz/material``
(LAMMPS mixes E* = E / (2 (1 − ν²)) for identical spheres, R* = R/2) and a
zero-friction ``linear_nohistory`` tangential model; the rigid flat walls
x = 0, x = L_x and the floor z = 0 are ``fix wall/lepton`` with the Hertz
energy U = (8/15) E_w √R (R − r)^{5/2}, E_w = E / (1 − ν²)
(``fix_modify energy yes``); gravity is ``fix addforce`` with the constant
force −m g (equal spheres). ``fix gravity`` and ``fix wall/gran`` do not act
during ``minimize``; these do. The ``energy v_ez`` option of ``fix addforce``
(E = m g z through an atom-style variable) is left out on purpose: FIRE with
etol = 0 never reads the energy, and the per-step evaluation of the atom-style
variable cost LAMMPS ~40 % of its step time at N = 314 (measured).
:func:`lammps_forces` evaluates that force field once, so the benchmark can
check LAMMPS and granular-dos give the same force for the same overlaps.

The wheel's executable needs the directory that holds the MPI library
(``libmpi.so.12`` of the ``mpich`` wheel, installed into the interpreter's
``lib``) on ``LD_LIBRARY_PATH``; :func:`lammps_env` adds it.
"""

from __future__ import annotations

import importlib.util
import math
import os
import re
import shutil
import subprocess
import sys
import sysconfig
import tempfile
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from hertz_forces import omega_bound


class LammpsNotAvailable(RuntimeError):
    """The LAMMPS executable (PyPI ``lammps[mpi]``) cannot be found or started."""


def _lib_dirs() -> list[Path]:
    cands = [Path(sys.prefix) / "lib", Path(sys.base_prefix) / "lib"]
    libdir = sysconfig.get_config_var("LIBDIR")
    if libdir:
        cands.append(Path(libdir))
    out: list[Path] = []
    for c in cands:
        if (c / "libmpi.so.12").exists() and c not in out:
            out.append(c)
    return out


def lammps_env() -> dict[str, str]:
    """Environment for the wheel's ``lmp``: the MPI library path, one OpenMP thread.

    Returns
    -------
    dict
        A copy of ``os.environ`` with ``LD_LIBRARY_PATH`` extended and
        ``OMP_NUM_THREADS=1`` (parallelism comes from MPI ranks).
    """
    env = dict(os.environ)
    extra = [str(d) for d in _lib_dirs()]
    if env.get("LD_LIBRARY_PATH"):
        extra.append(env["LD_LIBRARY_PATH"])
    env["LD_LIBRARY_PATH"] = os.pathsep.join(extra)
    env["OMP_NUM_THREADS"] = "1"
    return env


def lmp_executable() -> Path:
    """Path of the ``lmp`` binary shipped in the ``lammps`` wheel.

    Returns
    -------
    pathlib.Path
        The executable.

    Raises
    ------
    LammpsNotAvailable
        If the ``lammps`` package is not installed.
    """
    spec = importlib.util.find_spec("lammps")
    if spec is not None and spec.origin:
        exe = Path(spec.origin).parent / "lmp"
        if exe.exists():
            return exe
    which = shutil.which("lmp")
    if which:
        return Path(which)
    raise LammpsNotAvailable("LAMMPS not found: pip install -r benchmarks/requirements-lammps.txt")


def mpirun_executable() -> Path:
    """Path of ``mpirun`` from the ``mpich`` wheel (the ``mpi`` extra of ``lammps``).

    Returns
    -------
    pathlib.Path
        The launcher.

    Raises
    ------
    LammpsNotAvailable
        If no ``mpirun`` is installed.
    """
    for d in (Path(sys.prefix) / "bin", Path(sys.base_prefix) / "bin"):
        if (d / "mpirun").exists():
            return d / "mpirun"
    which = shutil.which("mpirun")
    if which:
        return Path(which)
    raise LammpsNotAvailable("mpirun not found: pip install 'lammps[mpi]'")


def lammps_version() -> str:
    """LAMMPS version reported by the executable, e.g. ``22 Jul 2025 - Update 4``.

    Returns
    -------
    str
        The version line.

    Raises
    ------
    LammpsNotAvailable
        If the executable does not start.
    """
    proc = subprocess.run([str(lmp_executable()), "-h"], capture_output=True, text=True,
                          env=lammps_env(), check=False)
    m = re.search(r"Large-scale Atomic/Molecular Massively Parallel Simulator - (.+)",
                  proc.stdout)
    if not m:
        raise LammpsNotAvailable(f"cannot start {lmp_executable()}: "
                                 f"{(proc.stdout + proc.stderr)[-500:]}")
    return m.group(1).strip()


@dataclass(frozen=True)
class System:
    """The packing problem in SI units (what both codes are given).

    Attributes
    ----------
    positions : ndarray, shape (N, 3)
        Sphere centres in m.
    radius : float
        Sphere radius in m (monodisperse: one ``wall/lepton`` law holds one radius).
    density : float
        Grain density in kg/m³.
    young, poisson : float
        Young's modulus in Pa and Poisson ratio.
    lx, ly : float
        Wall separation in x and periodic length in y, in m.
    gravity : float
        g in m/s².
    """

    positions: np.ndarray
    radius: float
    density: float
    young: float
    poisson: float
    lx: float
    ly: float
    gravity: float

    @property
    def n(self) -> int:
        """Number of spheres."""
        return int(self.positions.shape[0])

    @property
    def mass(self) -> float:
        """Mass of one sphere in kg."""
        return self.density * 4.0 / 3.0 * np.pi * self.radius**3

    @property
    def weight(self) -> float:
        """Weight m g of one sphere in N."""
        return self.mass * self.gravity


def write_data(path: Path, system: System) -> None:
    """Write a LAMMPS ``atom_style sphere`` data file (atomically, full precision).

    Parameters
    ----------
    path : pathlib.Path
        Destination.
    system : System
        Positions in m (y is wrapped into [0, L_y)), radius in m, density in kg/m³.
    """
    x = np.array(system.positions, dtype=float)
    x[:, 1] = np.mod(x[:, 1], system.ly)
    x[:, 1][x[:, 1] >= system.ly] = 0.0
    ztop = max(float(x[:, 2].max()) + 4.0 * system.radius, 4.0 * system.radius)
    lines = ["granular-dos benchmark packing (SI units)", "",
             f"{system.n} atoms", "1 atom types", "",
             f"0.0 {_num(system.lx)} xlo xhi", f"0.0 {_num(system.ly)} ylo yhi",
             f"0.0 {_num(ztop)} zlo zhi", "", "Atoms # sphere", ""]
    d, rho = _num(2.0 * system.radius), _num(system.density)
    lines += [f"{k + 1} 1 {d} {rho} {p[0]!r} {p[1]!r} {p[2]!r}"
              for k, p in enumerate(x.tolist())]
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(fd, "w") as fh:
        fh.write("\n".join(lines) + "\n")
    os.replace(tmp, path)


def read_dump(path: Path, n: int) -> np.ndarray:
    """The three columns after ``id`` of a ``write_dump custom id a b c`` file, sorted by id.

    Parameters
    ----------
    path : pathlib.Path
        The dump.
    n : int
        Expected number of atoms.

    Returns
    -------
    ndarray, shape (n, 3)
        E.g. positions in m or forces in N.
    """
    text = path.read_text().splitlines()
    start = next(k for k, line in enumerate(text) if line.startswith("ITEM: ATOMS")) + 1
    data = np.array([line.split() for line in text[start:start + n]], dtype=float)
    if data.shape != (n, 4):
        raise RuntimeError(f"{path}: expected {n} atoms, got {data.shape[0]} (atoms lost?)")
    return data[np.argsort(data[:, 0]), 1:4]


@dataclass(frozen=True)
class Protocol:
    """The settling protocol given to LAMMPS, stage for stage the one of
    ``simulate.packing.settle``.

    Attributes
    ----------
    softening : float
        Factor on the contact moduli during deposition.
    restitution : float
        Normal coefficient of restitution of the deposition dashpot
        (LAMMPS ``damping coeff_restitution``).
    drag_rate : float
        Global drag rate γ in 1/s: F = −γ m v during deposition (``fix viscous``).
    dt_deposition : float
        MD time step in s.
    free_fall_time : float
        Deposition runs at least this simulated time (s) ...
    ke_stop : float
        ... and stops once the kinetic energy is below ``ke_stop`` Σ m g R.
    max_deposition_time : float
        Limit on the simulated deposition time in s.
    levels : tuple of (float, float)
        FIRE minimisations after deposition: (factor on the moduli, tolerance on
        max_i |F_i| / (m g)); the last must use the true moduli (factor 1.0).
    dt_fire_factor : float
        FIRE's base time step is ``dt_fire_factor / ω_max`` (ω_max the Gershgorin
        bound at the start of each level).
    tmax : float
        LAMMPS ``min_modify tmax`` (largest FIRE step / base step).
    fire_walls : {"lepton", "variable"}
        How the conservative walls are written for ``minimize`` (see
        :func:`fire_script`).
    """

    softening: float
    restitution: float
    drag_rate: float
    dt_deposition: float
    free_fall_time: float
    ke_stop: float
    max_deposition_time: float
    levels: tuple[tuple[float, float], ...]
    dt_fire_factor: float = 0.2
    tmax: float = 9.5
    fire_walls: str = "lepton"


@dataclass
class StageRun:
    """One LAMMPS process.

    Attributes
    ----------
    name : str
        ``deposition`` or ``fireK``.
    loop_time : float
        LAMMPS "Loop time" in s.
    steps : int
        MD steps or FIRE iterations.
    wall_time : float
        Wall-clock time of the process in s (start-up, set-up and I/O included).
    stop_reason : str
        Why it stopped (LAMMPS's stopping criterion, ``halted``, ``time budget``).
    memory_mb : float
        LAMMPS's largest per-rank memory allocation in MB.
    cpu_time : float
        CPU seconds of the loop over all ranks (loop time × LAMMPS's "% CPU use"
        × ranks): on a shared machine less disturbed by other load than the loop time.
    trace : list of (float, float)
        FIRE stages: (seconds into the loop, LAMMPS's max per-atom force in N)
        every 1000 iterations (thermo ``cpu`` and ``fmax``).
    """

    name: str
    loop_time: float
    steps: int
    wall_time: float
    stop_reason: str
    memory_mb: float
    cpu_time: float = math.nan
    trace: list = field(default_factory=list)


@dataclass
class SettleResult:
    """What a LAMMPS settle produced.

    Attributes
    ----------
    positions : ndarray, shape (N, 3)
        Final centres in m (y wrapped into [0, L_y)).
    stages : list of StageRun
        Deposition, then one entry per FIRE level run.
    timed_out : bool
        True if the time budget ended the run.
    """

    positions: np.ndarray
    stages: list[StageRun]
    timed_out: bool

    @property
    def compute_time(self) -> float:
        """Sum of LAMMPS's "Loop time" over the stages, in s (set-up and I/O excluded)."""
        return float(sum(s.loop_time for s in self.stages))

    @property
    def wall_time(self) -> float:
        """Sum of the stages' process wall-clock times in s."""
        return float(sum(s.wall_time for s in self.stages))

    def fmax_at(self, seconds: float) -> float:
        """LAMMPS's own max per-atom force (N) ``seconds`` of loop time into the run.

        From the FIRE stages' thermo traces, stages laid end to end by their loop
        times; NaN before the first FIRE output or past the end of the run.
        """
        t0 = 0.0
        last = math.nan
        for st in self.stages:
            for t, f in st.trace:
                if t0 + t > seconds:
                    return last
                last = f
            t0 += st.loop_time
        return last if seconds <= t0 else math.nan

    @property
    def cpu_time(self) -> float:
        """Sum of the stages' loop CPU seconds over all ranks."""
        return float(sum(s.cpu_time for s in self.stages))


_HEADER = """units si
atom_style sphere
atom_modify map array
boundary f p fm
processors * * 1
comm_modify vel yes
read_data {data}
neighbor {skin!r} bin
neigh_modify delay 0 every 1 check yes
fix grav all addforce 0.0 0.0 {fz!r}
"""

_DUMP = "write_dump all custom {dump} id {cols} modify sort id format float %.17g\n"


def _force_field(system: System, e_scale: float, walls: str = "lepton") -> str:
    """Conservative minimisation force field: Hertz pairs and the three Hertz walls.

    ``walls="lepton"``: ``fix wall/lepton`` (exact; LAMMPS re-parses the
    expression every step, a fixed cost of about 0.3 ms per wall per step).
    ``walls="variable"``: ``fix addforce`` with atom-style variables holding the
    same law and its energy (exact; cost grows with N: cheaper at N of a few
    hundred, ~10x dearer at N = 10 000, measured).
    """
    if walls not in ("lepton", "variable"):
        raise ValueError(f"walls must be 'lepton' or 'variable', got {walls!r}")
    e = system.young * e_scale
    rad, lx, nu = _num(system.radius), _num(system.lx), _num(system.poisson)
    out = ("pair_style granular\n"
           f"pair_coeff * * hertz/material {_num(e)} 0.0 {nu} tangential linear_nohistory 0 0\n")
    if walls == "lepton":
        k = 8.0 / 15.0 * e / (1.0 - system.poisson**2) * math.sqrt(system.radius)
        law = f"{_num(k)}*({rad}-r)^2.5 {rad}"
        return out + (f"fix walls all wall/lepton xlo EDGE {law} xhi EDGE {law} zlo EDGE {law}"
                      " units box\nfix_modify walls energy yes\n")
    c = _num(4.0 / 3.0 * e / (1.0 - system.poisson**2) * math.sqrt(system.radius))

    def pos(expr: str) -> str:  # max(expr, 0) in LAMMPS's variable syntax
        return f"(0.5*(({expr})+abs({expr})))"

    lo, hi, fl = pos(f"{rad}-x"), pos(f"x-({lx}-{rad})"), pos(f"{rad}-z")
    return out + (f"variable wfx atom {c}*({lo}^1.5-{hi}^1.5)\n"
                  f"variable wfz atom {c}*{fl}^1.5\n"
                  f"variable wen atom 0.4*{c}*({lo}^2.5+{hi}^2.5+{fl}^2.5)\n"
                  "fix walls all addforce v_wfx 0.0 v_wfz energy v_wen\n"
                  "fix_modify walls energy yes\n")


def _num(value: float) -> str:
    """A float as LAMMPS reads it back exactly (shortest round-trip repr)."""
    return repr(float(value))


def _timeout(seconds: float | None) -> str:
    if seconds is None:
        return "off"
    s = max(int(np.ceil(seconds)), 1)
    return f"{s // 3600:02d}:{(s // 60) % 60:02d}:{s % 60:02d}"


def deposition_script(system: System, protocol: Protocol, data: Path, dump: Path,
                      timeout: float | None = None) -> str:
    """LAMMPS input of the damped deposition (velocity Verlet, ``fix nve``).

    Softened Hertz contacts with a restitution dashpot on every contact (walls
    too, as ``simulate.packing.settle``), the global drag (``fix viscous``) and gravity;
    stops (``fix halt``, checked every 25 steps) once the simulated time exceeds
    the free-fall time and KE < ``ke_stop`` Σ m g R. MD runs, so the walls are
    ``fix wall/gran`` (fast; it does not act in ``minimize``): with
    ``hertz/material`` it uses E* = E_w / (2 (1 − ν²)), R* = R (measured), so
    E_w = 2E gives the rigid-wall law E* = E / (1 − ν²) of docs/conventions.md.

    Parameters
    ----------
    system : System
        The problem (SI); its positions are those in ``data``.
    protocol : Protocol
        Deposition parameters.
    data, dump : pathlib.Path
        Input data file and output dump of the final positions.
    timeout : float, optional
        Wall-clock budget in s.

    Returns
    -------
    str
        The input script.
    """
    p = protocol
    ke_abs = p.ke_stop * system.n * system.weight * system.radius
    steps = int(np.ceil(p.max_deposition_time / p.dt_deposition))
    e = system.young * p.softening
    law = (f"hertz/material {_num(2.0 * e)} {_num(p.restitution)} {_num(system.poisson)}"
           " damping coeff_restitution tangential linear_nohistory 0 0")
    return (_HEADER.format(data=data, skin=float(0.2 * system.radius), fz=-float(system.weight))
            + "pair_style granular\n"
            + f"pair_coeff * * hertz/material {_num(e)} {_num(p.restitution)}"
              f" {_num(system.poisson)} damping coeff_restitution tangential"
              " linear_nohistory 0 0\n"
            + f"fix floor all wall/gran granular {law} zplane 0.0 NULL\n"
            + f"fix sides all wall/gran granular {law} xplane 0.0 {_num(system.lx)}\n"
            + f"timer timeout {_timeout(timeout)} every 10\n"
            + f"timestep {_num(p.dt_deposition)}\n"
            + "fix nve all nve\n"
            + f"fix drag all viscous {_num(p.drag_rate * system.mass)}\n"
            + "compute ke all ke\n"
            + f"variable landed equal (time>{_num(p.free_fall_time)})*(c_ke<{_num(ke_abs)})\n"
            + "fix halt all halt 25 v_landed > 0.5 error continue\n"
            + "thermo_style custom step time c_ke fmax\nthermo 5000\n"
            + f"run {steps}\n"
            + _DUMP.format(dump=dump, cols="x y z"))


def fire_script(system: System, protocol: Protocol, data: Path, dump: Path, e_scale: float,
                tol: float, dt: float, timeout: float | None = None,
                maxiter: int = 10_000_000) -> str:
    """LAMMPS input of one conservative FIRE minimisation (``min_style fire``).

    LAMMPS's FIRE is FIRE 2.0 (Guénolé et al. 2020; semi-implicit Euler, half
    step back, delay 20, f_inc 1.1, f_dec 0.5, α 0.25, f_α 0.99, tmin 0.02 — the
    defaults, stated here), run to max_i |F_i| ≤ tol m g (``min_modify norm max``).

    Parameters
    ----------
    system : System
        The problem (SI).
    protocol : Protocol
        For ``tmax``.
    data, dump : pathlib.Path
        Input data file and output dump.
    e_scale : float
        Factor on the moduli.
    tol : float
        Force tolerance in units of m g.
    dt : float
        Base time step in s.
    timeout : float, optional
        Wall-clock budget in s.
    maxiter : int
        Iteration and force-evaluation limit.

    Returns
    -------
    str
        The input script.
    """
    return (_HEADER.format(data=data, skin=float(0.1 * system.radius), fz=-float(system.weight))
            + _force_field(system, e_scale, protocol.fire_walls)
            + f"timer timeout {_timeout(timeout)} every 10\n"
            + f"timestep {_num(dt)}\n"
            + "min_style fire\n"
            + f"min_modify norm max dmax {_num(0.1 * system.radius)} tmax {_num(protocol.tmax)}"
              " integrator eulerimplicit halfstepback yes delaystep 20 dtgrow 1.1"
              " dtshrink 0.5 alpha0 0.25 alphashrink 0.99 tmin 0.02\n"
            + "thermo_style custom step cpu fnorm fmax\nthermo 1000\n"
            + f"minimize 0.0 {_num(tol * system.weight)} {maxiter} {maxiter}\n"
            + _DUMP.format(dump=dump, cols="x y z"))


def _launch(script: str, name: str, wd: Path, nprocs: int) -> tuple[str, float]:
    inp, log = wd / f"in.{name}", wd / f"log.{name}"
    inp.write_text(script)
    cmd = [str(lmp_executable()), "-in", str(inp), "-log", str(log), "-screen", "none",
           "-nocite"]
    if nprocs > 1:
        cmd = [str(mpirun_executable()), "-np", str(nprocs)] + cmd
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, env=lammps_env(), cwd=wd,
                          check=False)
    wall = time.perf_counter() - t0
    text = log.read_text() if log.exists() else ""
    if proc.returncode != 0:
        raise RuntimeError(f"LAMMPS stage {name} failed (exit {proc.returncode}):\n"
                           f"{proc.stdout[-2000:]}\n{proc.stderr[-2000:]}\n{text[-3000:]}")
    return text, wall


def _run(script: str, name: str, wd: Path, nprocs: int, n: int) -> tuple[StageRun, np.ndarray]:
    text, wall = _launch(script, name, wd, nprocs)
    loops = [float(t) for t in re.findall(r"^Loop time of ([0-9.eE+-]+) on", text, re.M)]
    steps = [int(s) for s in re.findall(r" for (\d+) steps with", text)]
    mem = [float(v) for v in
           re.findall(r"memory allocation \(min/avg/max\) = \S+ \| \S+ \| (\S+)", text)]
    trace = []
    if "minimize" in text:
        heads = list(re.finditer(r"^\s*Step\s+CPU\s+Fnorm\s+Fmax\s*$", text, re.M))
        body = text[heads[-1].end():] if heads else ""
        for line in body.splitlines()[1:]:
            parts = line.split()
            if len(parts) != 4 or not parts[0].isdigit():
                break
            trace.append((float(parts[1]), float(parts[3])))
    use = re.findall(r"^([0-9.]+)% CPU use with (\d+) MPI tasks", text, re.M)
    cpu = sum(t * float(p) / 100.0 * int(k) for t, (p, k) in zip(loops, use, strict=False))
    stop = re.search(r"Stopping criterion = (.+)", text)
    if stop:
        reason = stop.group(1).strip()
    elif "Fix halt condition" in text:
        reason = "landed"
    else:
        reason = "step limit"
    if "Wall time limit reached" in text:  # LAMMPS's warning when ``timer timeout`` hits
        reason = "time budget"
    return (StageRun(name, float(sum(loops)), int(sum(steps)), wall, reason,
                     max(mem, default=float("nan")), float(cpu), trace),
            read_dump(wd / f"{name}.dump", n))


def run_settle(system: System, protocol: Protocol, *, nprocs: int = 2,
               timeout: float | None = None, workdir: Path | None = None,
               maxiter: int = 10_000_000) -> SettleResult:
    """Settle ``system`` in LAMMPS: damped deposition, then FIRE level by level.

    Each stage is one ``lmp`` process (under ``mpirun -np nprocs`` if nprocs > 1,
    with ``processors * * 1``); positions pass between stages at full precision
    (``%.17g``). The FIRE base time step of each level is
    ``dt_fire_factor / ω_max``, ω_max the Gershgorin bound at the level's start
    positions (:func:`hertz_forces.omega_bound`), as ``simulate.packing.settle`` does.

    Parameters
    ----------
    system : System
        Initial placement, material and container (SI).
    protocol : Protocol
        Deposition and minimisation parameters.
    nprocs : int
        MPI ranks.
    timeout : float, optional
        Budget in s of LAMMPS wall time over all stages (``timer timeout``); the
        run stops where the budget ends and returns the positions it reached.
    workdir : pathlib.Path, optional
        Keep inputs, logs and dumps here (a temporary folder otherwise).
    maxiter : int
        FIRE iteration limit per level.

    Returns
    -------
    SettleResult
        Final positions and per-stage timings.
    """
    if nprocs < 1:
        raise ValueError(f"nprocs must be >= 1, got {nprocs}")
    if not protocol.levels or protocol.levels[-1][0] != 1.0:
        raise ValueError("the last minimisation level must use the true moduli (factor 1.0)")
    own = workdir is None
    wd = Path(tempfile.mkdtemp(prefix="lmp-settle-")) if own else Path(workdir)
    wd.mkdir(parents=True, exist_ok=True)
    radii = np.full(system.n, system.radius)
    masses = np.full(system.n, system.mass)
    try:
        data = wd / "start.data"
        write_data(data, system)
        run, pos = _run(deposition_script(system, protocol, data, wd / "deposition.dump",
                                          timeout), "deposition", wd, nprocs, system.n)
        stages = [run]
        timed_out = run.stop_reason == "time budget"
        for k, (e_scale, tol) in enumerate(protocol.levels):
            left = None if timeout is None else timeout - sum(s.wall_time for s in stages)
            if timed_out or (left is not None and left < 1.0):
                timed_out = True
                break
            data = wd / f"level{k}.data"
            write_data(data, replace(system, positions=pos))
            omega = omega_bound(pos, radii, masses, young=system.young * e_scale,
                                poisson=system.poisson, lx=system.lx, ly=system.ly)
            name = f"fire{k}"
            # never above 10 deposition steps (guards a bed with no contacts yet)
            dt = min(protocol.dt_fire_factor / omega, 10.0 * protocol.dt_deposition)
            run, pos = _run(fire_script(system, protocol, data, wd / f"{name}.dump", e_scale,
                                        tol, dt, left, maxiter),
                            name, wd, nprocs, system.n)
            stages.append(run)
            timed_out = run.stop_reason == "time budget"
        return SettleResult(positions=pos, stages=stages, timed_out=timed_out)
    finally:
        if own:
            shutil.rmtree(wd, ignore_errors=True)


def lammps_forces(system: System, e_scale: float = 1.0, walls: str = "lepton") -> np.ndarray:
    """Forces (N, 3) in N of LAMMPS's minimisation force field at ``system.positions``.

    The header and force field of :func:`fire_script` evaluated once (``run 0``,
    one rank): Hertz pairs, the three Hertz walls and gravity. For checking
    LAMMPS against an independent evaluation on small configurations.

    Parameters
    ----------
    system : System
        Positions (m), material and container.
    e_scale : float
        Factor on the moduli.
    walls : {"lepton", "variable"}
        Wall implementation (see :func:`fire_script`).

    Returns
    -------
    ndarray, shape (N, 3)
        Net force on each sphere in N.
    """
    with tempfile.TemporaryDirectory(prefix="lmp-check-") as tmp:
        wd = Path(tmp)
        write_data(wd / "check.data", system)
        script = (_HEADER.format(data=wd / "check.data", skin=float(0.1 * system.radius),
                                 fz=-float(system.weight))
                  + _force_field(system, e_scale, walls) + "run 0\n"
                  + _DUMP.format(dump=wd / "check.dump", cols="fx fy fz"))
        _launch(script, "check", wd, 1)
        return read_dump(wd / "check.dump", system.n)
