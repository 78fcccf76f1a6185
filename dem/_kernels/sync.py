"""A spin barrier for threads that stay inside one parallel region (``prange`` has no barrier).

The threaded step meets two barriers per step (after the pair forces, after the gather-kick).
Opening an OpenMP region for each phase costs a fork and a join, and with libgomp's short spin
(``dem.jit.GOMP_SPINCOUNT``) the waiting thread sleeps in the kernel at each join, so every phase
started with a wake-up: on a KVM guest that cost tens of microseconds per phase. Here the team of
threads enters one region per Verlet-list interval and meets at :func:`barrier`, which

1. spins on the barrier's generation counter with the CPU's pause hint for ``SPIN`` rounds
   (microseconds: a phase imbalance is shorter than that on an idle machine), then
2. calls ``sched_yield`` between polls, so that on a machine shared with other processes the
   waiting thread hands its core to whoever the scheduler runs next instead of holding it.

``join`` first checks that the team really runs at the same time (each of the ``nt`` iterations of
the ``prange`` on its own thread): a threading layer that queued two iterations on one thread
would otherwise deadlock at the first barrier. After ``JOIN_POLLS`` yields without the whole team,
the first thread closes the team (a compare-and-swap), every thread returns False, and the caller
runs the steps the other way.

Atomics are LLVM ``atomicrmw`` / ``cmpxchg`` / atomic loads on an int64 array (sequentially
consistent: every write before a barrier is seen by every thread after it).
"""
import platform
import sys

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

from ..jit import INLINE, njit

#: pause-hint polls before the barrier starts yielding (about 10–50 µs on x86)
SPIN = 2000
#: yields a thread waits at ``join`` for the rest of the team (about 0.1–1 s) before giving up
JOIN_POLLS = 200000
#: barrier array layout (int64): count at 0, generation at 8 (own cache lines), join state at 16
BAR_SIZE = 24
_COUNT, _GEN, _JOIN = 0, 8, 16
_CLOSED = -(1 << 40)

#: the LLVM intrinsic of the spin-wait hint (Numba's LLVM has no inline-asm parser)
_PAUSE = {"x86_64": ("llvm.x86.sse2.pause", []), "AMD64": ("llvm.x86.sse2.pause", []),
          "aarch64": ("llvm.aarch64.hint", [1]), "arm64": ("llvm.aarch64.hint", [1])
          }.get(platform.machine())


def _int64_vector(ary):
    return isinstance(ary, types.Array) and ary.dtype == types.int64 and ary.ndim == 1


def _on_item(emit, void=False):
    """Codegen of an intrinsic f(ary, idx, *values): emit(builder, pointer to ary[idx], *values)."""
    def codegen(context, builder, signature, args):
        a = context.make_array(signature.args[0])(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, signature.args[0], a, [args[1]])
        res = emit(builder, ptr, *args[2:])
        return context.get_dummy_value() if void else res
    return codegen


@intrinsic
def atomic_add(typingctx, ary, idx, val):
    """ary[idx] += val atomically; the old value."""
    if _int64_vector(ary):
        return (types.int64(ary, types.intp, types.int64),
                _on_item(lambda b, ptr, v: b.atomic_rmw("add", ptr, v, "seq_cst")))


@intrinsic
def atomic_load(typingctx, ary, idx):
    """ary[idx], read atomically."""
    if _int64_vector(ary):
        return types.int64(ary, types.intp), _on_item(lambda b, ptr: b.load_atomic(ptr, "seq_cst", 8))


@intrinsic
def atomic_store(typingctx, ary, idx, val):
    """ary[idx] = val atomically."""
    if _int64_vector(ary):
        return (types.void(ary, types.intp, types.int64),
                _on_item(lambda b, ptr, v: b.store_atomic(v, ptr, "seq_cst", 8), void=True))


@intrinsic
def atomic_cas(typingctx, ary, idx, expect, val):
    """If ary[idx] == expect: ary[idx] = val and True; else False (atomically)."""
    if _int64_vector(ary):
        return (types.boolean(ary, types.intp, types.int64, types.int64),
                _on_item(lambda b, ptr, e, v: b.extract_value(b.cmpxchg(ptr, e, v, "seq_cst", "seq_cst"), 1)))


@intrinsic
def cpu_relax(typingctx):
    """The CPU's spin-wait hint (x86 ``pause``, ARM ``yield``); nothing elsewhere."""
    sig = types.void()

    def codegen(context, builder, signature, args):
        if _PAUSE is not None:
            name, args = _PAUSE
            i32 = ir.IntType(32)
            fn = cgutils.get_or_insert_function(
                builder.module, ir.FunctionType(ir.VoidType(), [i32] * len(args)), name)
            builder.call(fn, [ir.Constant(i32, a) for a in args])
        return context.get_dummy_value()
    return sig, codegen


@intrinsic
def sched_yield(typingctx):
    """POSIX ``sched_yield()``: give the core to another runnable thread, if any."""
    sig = types.void()

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(ir.IntType(32), [])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "sched_yield")
        builder.call(fn, [])
        return context.get_dummy_value()
    return sig, codegen


#: CLOCK_MONOTONIC of clock_gettime (no clock elsewhere: :func:`monotonic` then returns 0)
_MONOTONIC = {"linux": 1, "darwin": 6}.get(sys.platform)


@intrinsic
def monotonic(typingctx):
    """Seconds of POSIX ``clock_gettime(CLOCK_MONOTONIC)`` (a vDSO call, tens of ns); 0.0 on a
    system without it. For the threads' load balance only, never for a result."""
    sig = types.float64()

    def codegen(context, builder, signature, args):
        f64 = ir.DoubleType()
        if _MONOTONIC is None:
            return ir.Constant(f64, 0.0)
        i64 = ir.IntType(64)
        i32 = ir.IntType(32)
        spec = cgutils.alloca_once(builder, ir.ArrayType(i64, 2))
        fnty = ir.FunctionType(i32, [i32, spec.type])
        fn = cgutils.get_or_insert_function(builder.module, fnty, "clock_gettime")
        builder.call(fn, [ir.Constant(i32, _MONOTONIC), spec])
        zero = ir.Constant(i32, 0)
        sec = builder.load(builder.gep(spec, [zero, zero]))
        nsec = builder.load(builder.gep(spec, [zero, ir.Constant(i32, 1)]))
        return builder.fadd(builder.sitofp(sec, f64), builder.fmul(builder.sitofp(nsec, f64), ir.Constant(f64, 1e-9)))
    return sig, codegen


@njit(**INLINE)
def _wait_change(bar, idx, old):
    polls = 0
    while atomic_load(bar, idx) == old:
        polls += 1
        if polls < SPIN:
            cpu_relax()
        else:
            sched_yield()


@njit(**INLINE)
def barrier(bar, nt):
    """Wait until all nt threads of the team have called it (the count resets itself)."""
    gen = atomic_load(bar, _GEN)
    if atomic_add(bar, _COUNT, 1) == nt - 1:
        atomic_store(bar, _COUNT, 0)
        atomic_add(bar, _GEN, 1)
    else:
        _wait_change(bar, _GEN, gen)


@njit(**INLINE)
def join(bar, nt):
    """Called once by each of the nt iterations of a prange, first thing: True when all nt run at
    the same time (then every later barrier is safe), False for every one of them otherwise.
    bar[_JOIN] must be 0 before the region (:func:`new_barrier`)."""
    k = atomic_add(bar, _JOIN, 1)
    if k < 0:
        return False  # the team was closed before this iteration started
    polls = 0
    while True:
        c = atomic_load(bar, _JOIN)
        if c < 0:
            return False
        if c >= nt:
            return True
        polls += 1
        if polls < SPIN:
            cpu_relax()
        else:
            sched_yield()
            if polls > JOIN_POLLS and atomic_cas(bar, _JOIN, c, _CLOSED + c):
                return False
