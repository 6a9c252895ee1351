"""Raw memory and C calls from compiled kernels: what lets batch.py step a C engine (MuJoCo's ``mj_step``)
inside its loop over sub-envs, without a return to Python per substep.

Addresses are plain integers (uint64) handed in as data, so the kernels stay cacheable: an address is a
value of this process, never part of the compiled code.
"""

from __future__ import annotations

from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def load_f64(typingctx, address):
    """The float64 at ``address``."""
    def codegen(context, builder, signature, args):
        pointer = builder.inttoptr(args[0], ir.DoubleType().as_pointer())
        return builder.load(pointer)

    return types.float64(types.uint64), codegen


@intrinsic
def store_f64(typingctx, address, value):
    """Write the float64 ``value`` at ``address``."""
    def codegen(context, builder, signature, args):
        pointer = builder.inttoptr(args[0], ir.DoubleType().as_pointer())
        builder.store(args[1], pointer)
        return context.get_dummy_value()

    return types.void(types.uint64, types.float64), codegen


@intrinsic
def call_void_2(typingctx, function, first, second):
    """Call the C function ``void f(void*, void*)`` at address ``function`` with two addresses."""
    def codegen(context, builder, signature, args):
        pointer_type = ir.IntType(8).as_pointer()
        function_type = ir.FunctionType(ir.VoidType(), [pointer_type, pointer_type])
        callee = builder.inttoptr(args[0], function_type.as_pointer())
        builder.call(callee, [builder.inttoptr(args[1], pointer_type), builder.inttoptr(args[2], pointer_type)])
        return context.get_dummy_value()

    return types.void(types.uint64, types.uint64, types.uint64), codegen
