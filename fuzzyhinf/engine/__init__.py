"""The engine: the closed loop's RK4 step described once, run compiled or in CasADi's virtual machine.

Modules, top-down: :mod:`~fuzzyhinf.engine.step` (the step description),
:mod:`~fuzzyhinf.engine.vm` (its MX form, the virtual machine's runs and
backend), :mod:`~fuzzyhinf.engine.csource`, :mod:`~fuzzyhinf.engine.cblocks`
and :mod:`~fuzzyhinf.engine.cstep` (its C, scalar and SIMD lanes: branches and
loops over rules), :mod:`~fuzzyhinf.engine.abi` (the C interface, one table),
:mod:`~fuzzyhinf.engine.native` (the driver and the model libraries),
:mod:`~fuzzyhinf.engine.compiled` (the compiled backend),
:mod:`~fuzzyhinf.engine.libcache` and :mod:`~fuzzyhinf.engine.compiler`
(compiling, caching, loading), :mod:`~fuzzyhinf.engine.integrator`
(:class:`RK4Integrator`, what the studies use) and
:mod:`~fuzzyhinf.engine.results`.
"""
from .compiler import find_compiler
from .integrator import THREADS_ENV, RK4Integrator, batch_threads
from .libcache import cache_dir, cache_limit
from .results import BatchTrajectory, SimulationDiverged, Trajectory

__all__ = ["RK4Integrator", "SimulationDiverged", "Trajectory", "BatchTrajectory", "batch_threads", "THREADS_ENV",
           "find_compiler", "cache_dir", "cache_limit"]
