"""The compiled closed loop: the control law and the controller's own states run inside ``mj_step``.

Design. A numba ``@cfunc`` is installed as MuJoCo's control callback (``mujoco.set_mjcb_control``); MuJoCo calls
it once per physics step after the position and velocity sensors and before actuation, so it sees the same fresh
``sensordata`` as the Python loop's ``mj_step1``. Per step it does what the Python loop of :mod:`fjr_mujoco.simulate`
does: reference, control law every ``control_every`` steps (with the exact zero-order-hold update of the
controller's states), the divergence test (same limits, non-finite values), the per-joint peak |u|, one record row
every ``record_every`` steps (and the row at which a run stops), then ``ctrl``. Python steps ``mj_step(m, d,
nstep=chunk)`` and looks at the outcome between chunks (divergence, MuJoCo's bad-acceleration counter, Ctrl-C).
The step and the reference are inlined into the callback (numba's ``inline="always"``): a call that passes numpy
arrays costs about 40 ns in numba. The callback is compiled once for every law (it is most of the compile time);
the law runs as one call through the address of its *entry*, held in the sim buffer: a cfunc taking the buffer's
address and t, compiled per law (``law_entry_template.py``), which makes the law's views of the buffer and inlines
the law and its helpers. Only the generated dynamics stay calls inside a law. A registered law without the inline
flag works too, as one more call.

Per-simulation state. Everything the callback reads or writes lives in a float64 buffer of the simulation (the
*sim buffer*: header, law parameters, controller states, held torque and signals, reference parameters, peak |u|)
and a record array; the buffer's address and a magic word sit in ``mjData.userdata`` (2 words). Parallel
simulations (``mujoco.batch.Batch``) never share state: each has its own userdata row. A MjData without the magic
word (any other simulation, a Python-path run, or after MuJoCo's automatic reset on a bad acceleration zeroed the
userdata) is left untouched by the callback. The model needs ``nuserdata >= 2``: :func:`with_userdata` makes an
exact copy of any compiled model with that size (its MJB image with the one size field changed, checked).

Raw pointers. The callback gets ``mjModel*``/``mjData*``; the offsets of ``time``, ``warning[BADQACC].number``,
``ctrl``, ``qfrc_applied``, ``userdata``, ``sensordata`` and ``actuator_force`` (read on a motor with MuJoCo's
actuator delay, :data:`~fjr_mujoco.compiled.buffer.H_DELAYED`) inside ``mjData`` are found once per process by
scanning a probe MjData for the numpy arrays' addresses (and for sentinel values written into ``time`` and the
counter), and :func:`~fjr_mujoco.compiled.layout.verify_layout` checks them against every simulation's own MjData
before its first step; a
mismatch raises :class:`~fjr_mujoco.compiled.layout.LayoutError` and nothing is stepped.

What compiles (:func:`~fjr_mujoco.compiled.kernel.unsupported` says why not, and ``simulate(backend="compiled")``
refuses with that reason):
:class:`~fjr_mujoco.controllers.dsc.DSCController` (its options ``filter_init``, ``theta_bounds``; any other
option at a non-default value is refused), :class:`~fjr_mujoco.controllers.backstepping.BacksteppingController`
(every law and option, any n: CasADi's graph of the law's pieces written out as numba code by
:mod:`fjr_mujoco.compiled.laws.backstepping`),
with :class:`~fjr_mujoco.bounds.PolynomialBounds` bounding functions, the five model-based baselines on their
nominal model (:mod:`fjr_mujoco.compiled.laws.baselines`), references :class:`~fjr_mujoco.reference.Sinusoid` and
:class:`~fjr_mujoco.reference.PointToPoint` (degree 5), every MuJoCo integrator (RK4 calls the callback at
each of its 4 stages: the law runs at the first, inside the step's mj_forward, and the callback returns at the
others, so the torque and disturbance are held over the step and the law's states advance once per control period,
as the Python loop's mj_forward + mj_step; a call at a time that is not the next stage's stops the run with
SimulationError), and disturbances given as
:class:`~fjr_mujoco.stepping.TorqueTerms` (those of :func:`~fjr_mujoco.perturb.make_disturbance` and the paper's
case b), on motors with or without MuJoCo's actuator delay (the callback writes the command, MuJoCo applies the
delayed one; the record's applied torque is read back from ``actuator_force``). The non-ideal sensing wrapper
compiles around any of these (:mod:`fjr_mujoco.compiled.laws.nonideal`: its numpy noise is drawn in Python
between chunks, ``Kernel.before_chunk``, alone or in a batch). A controller class
can be added with :func:`~fjr_mujoco.compiled.kernel.register_kernel` (a builder returning a
:class:`~fjr_mujoco.compiled.kernel.Kernel`) or by giving the controller a ``fast_kernel()`` method.

The control callback is global to the process: compiled runs install it for their duration and restore the
previous one, so Python-path runs before and after are unaffected (and, inside, ignored by it: no magic word), but
two compiled runs must not step in different Python threads at once; run them in processes or in one
:func:`fjr_mujoco.compiled.batch.simulate_batch`.

Layout of the subpackage, each module importing only those above it (and the plain layer: ``stepping``,
``controllers``, ``reference``, ``robot``, ``errors``, ``atomic``; never ``simulate``, ``run`` or the front ends):
``jit`` (numba helpers), ``layout`` (mjData offsets, the userdata copy), ``slots`` (the named layouts of a law's
parameters, states and signals, shared by its builder and its law), ``reference``, ``kernel`` (Kernel, the
registry), ``buffer`` (the sim buffer and the outcome), ``codegen`` (generated modules and the cache), ``dynamics``
and ``sx_numba`` and ``f64x2`` (the baselines' generated dynamics), ``laws/`` (dsc, backstepping, baselines,
nonideal), ``loop`` (the step loop), ``batch`` (many simulations on ``mujoco.batch``). ``callback_template.py`` is
read as text, never imported.
"""

from __future__ import annotations

from fjr_mujoco.compiled.batch import simulate_batch
from fjr_mujoco.compiled.buffer import STATUS_DIVERGED, STATUS_RUNNING, SimBuffer, make_buffer, outcome, reset_state
from fjr_mujoco.compiled.codegen import cache_dir, cache_info, cached_module, clear_cache, compiled_callback
from fjr_mujoco.compiled.kernel import (
    CHUNK,
    FIRST_CHUNK,
    Kernel,
    compiled_kernel,
    kernel_for,
    register_kernel,
    unsupported,
)
from fjr_mujoco.compiled.laws import register_builtin
from fjr_mujoco.compiled.layout import (
    MAGIC,
    DataLayout,
    LayoutError,
    counts_by_name,
    data_layout,
    find_layout,
    verify_layout,
    warning_numbers,
    with_userdata,
)
from fjr_mujoco.compiled.loop import installed, replay_to_stop, run_loop

register_builtin()

__all__ = ["CHUNK", "FIRST_CHUNK", "MAGIC", "STATUS_DIVERGED", "STATUS_RUNNING", "DataLayout", "Kernel", "LayoutError",
           "SimBuffer", "cache_dir", "cache_info", "cached_module", "clear_cache", "compiled_callback",
           "compiled_kernel", "counts_by_name", "data_layout", "find_layout", "installed", "kernel_for", "make_buffer",
           "outcome", "register_kernel", "replay_to_stop", "reset_state", "run_loop", "simulate_batch", "unsupported",
           "verify_layout", "warning_numbers", "with_userdata"]
