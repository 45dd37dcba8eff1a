"""Two memory hints for the search kernels (planners/search/kernels.py), neither of which
changes what a kernel computes.

- `prefetch_row(array, i)` asks the CPU to start loading the cache line of `array[i, 0, ...]`
  and returns at once. A large search reads its cell table, its records and its heap at
  random: each read is a cache miss of ~100 ns, and one expansion's fifteen successors used to
  pay theirs one after another. Issued together, the misses overlap. It is LLVM's
  `llvm.prefetch`, which never faults, so an index out of range only wastes the hint.
- `borrowed(array)` is the same array without a reference count. numba counts the references
  of every array handed to a function with an atomic add and subtract (NRT_incref/decref);
  in the expansion loop, where every successor's heuristic and every routing lookup is such a
  call, those atomics took 28% of a search under a learned cost. A kernel whose caller keeps
  the arrays alive for the whole call (`planners.search.kernels.improve`) runs on borrowed
  views, whose count updates do nothing. A borrowed view must not outlive the call: never
  return or store one.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.core import cgutils
from numba.extending import intrinsic

_READ, _KEEP_IN_ALL_LEVELS, _DATA_CACHE = 0, 3, 1  # llvm.prefetch's rw, locality, cache type


@intrinsic
def prefetch_row(typingctx, array, row):
    """Prefetch the cache line holding the first element of row `row` of `array`."""
    if not isinstance(array, types.Array) or not isinstance(row, types.Integer):
        return None

    def codegen(context, builder, signature, args):
        array_type, row_type = signature.args
        data = context.make_array(array_type)(context, builder, value=args[0])
        index = context.cast(builder, args[1], row_type, types.intp)
        zero = context.get_constant(types.intp, 0)
        pointer = cgutils.get_item_pointer(
            context, builder, array_type, data, [index] + [zero] * (array_type.ndim - 1)
        )
        byte_pointer = ir.IntType(8).as_pointer()
        i32 = ir.IntType(32)
        hint = cgutils.get_or_insert_function(
            builder.module,
            ir.FunctionType(ir.VoidType(), [byte_pointer, i32, i32, i32]),
            "llvm.prefetch.p0",
        )
        builder.call(
            hint,
            [
                builder.bitcast(pointer, byte_pointer),
                i32(_READ),
                i32(_KEEP_IN_ALL_LEVELS),
                i32(_DATA_CACHE),
            ],
        )
        return context.get_dummy_value()

    return types.void(array, row), codegen


@intrinsic
def borrowed(typingctx, array):
    """`array` without its reference count (no meminfo, no parent object): see above."""
    if not isinstance(array, types.Array):
        return None

    def codegen(context, builder, signature, args):
        view = context.make_array(signature.args[0])(context, builder, value=args[0])
        view.meminfo = cgutils.get_null_value(view.meminfo.type)
        view.parent = cgutils.get_null_value(view.parent.type)
        return view._getvalue()

    return array(array), codegen
