"""Compiled kernels that call another compiled kernel through its address, not a linked copy.

A numba function that calls another by name links the callee's whole LLVM module into its own
and LLVM re-optimises it there (numba's ``add_linking_library``): for a large per-case kernel
(``chain_nl._case``, ``single_link_nl.terms``, ``chain_numba._case_ws``) seconds of a cold
compile for every caller, and machine code that never runs (the calls resolve to the callee's
own symbol).  Here a caller takes the callee's address and a type token as two integers and
calls it with ``call_at(addr, token, *args)``:

* ``address(callee, like)``: the callee compiled (or loaded from numba's disk cache) for the
  types of the values ``like``, as (address of its machine code, token); found again by numba's
  fingerprint of ``like`` (~0.5 µs).  The token is a CRC-32 of the signature's text (two
  signatures of one callee sharing it: a chance of 2⁻³² per pair).
* ``call_at`` (an intrinsic): a call of that address with numba's own calling convention, the
  arguments' types those of the call site, and the callee's exceptions propagated.  The call
  site's signature is compiled in as a constant; ``call_at`` checks it against the token and
  raises where they differ (a caller handed the address of another signature), so an address
  never runs on arguments of other types.

The same machine code runs on the same values as through a direct call, so the bits do not
change; a caller takes two integers (no unboxing of a function object per call: numba's
first-class functions look the compiled version up by its signature at every call, ~50 µs for
``chain_nl._case``'s), and caches as any kernel (the address is an argument, never a constant
of its code).  Importing this module needs numba.
"""

from __future__ import annotations

import zlib

from numba import typeof, types
from numba.core import cgutils
from numba.extending import intrinsic

#: (address, token) of ``address``, by callee and fingerprint of ``like``
_ADDRESSES: dict = {}


def token_of(arg_types: tuple) -> int:
    """The type token of a callee signature void(*arg_types) (a CRC-32 of its text)."""
    return zlib.crc32(str(types.void(*arg_types)).encode())


def address(callee, like: tuple) -> tuple[int, int]:
    """(address, token) of ``callee`` (a numba dispatcher) compiled for the types of the values
    ``like`` (the arguments as its compiled callers pass them), for ``call_at``."""
    from numba._dispatcher import compute_fingerprint

    key = (callee, compute_fingerprint(like))
    hit = _ADDRESSES.get(key)
    if hit is None:
        arg_types = tuple(typeof(v) for v in like)
        sig = types.void(*arg_types)
        callee.compile(sig)
        cres = callee.get_compile_result(sig)
        addr = cres.library.get_pointer_to_function(cres.fndesc.llvm_func_name)
        hit = _ADDRESSES[key] = (int(addr), token_of(arg_types))
    return hit


#: ``address_by``'s answers by callee and the identity of the anchor (kept)
_BY_ANCHOR: dict = {}


def address_by(callee, anchor, like) -> tuple[int, int]:
    """``address(callee, like())`` found again by the identity of ``anchor`` (an object that
    lives as long as the model: its constants' tuple, say), without building ``like`` or
    fingerprinting it: for a caller that asks per call (a stepped run's every stage).  A
    wrong hit cannot run: ``call_at`` checks the token against the call site's types.  The
    anchors are kept (so their ids stay theirs), at most 64 (then all are dropped)."""
    key = (callee, id(anchor))
    hit = _BY_ANCHOR.get(key)
    if hit is None or hit[0] is not anchor:
        if len(_BY_ANCHOR) > 64:
            _BY_ANCHOR.clear()
        hit = _BY_ANCHOR[key] = (anchor, address(callee, like()))
    return hit[1]


@intrinsic
def call_at(typingctx, addr, token, *args):
    """``f(*args)`` for the compiled function f at ``addr`` whose type token (``address``) is
    ``token``; raises ``TypeError`` where the token is not the call site's (void result)."""
    arg_types = tuple(args[0]) if len(args) == 1 and isinstance(args[0], types.StarArgTuple) \
        else tuple(args)
    expected = token_of(arg_types)
    sig = types.void(addr, token, types.StarArgTuple(arg_types))

    def codegen(context, builder, signature, llargs):
        vals = cgutils.unpack_tuple(builder, llargs[2], len(arg_types))
        bad = builder.icmp_unsigned("!=", llargs[1], context.get_constant(types.int64, expected))
        with builder.if_then(bad, likely=False):
            context.call_conv.return_user_exc(
                builder, TypeError, ("call_at: the address is of another signature",))
        llty = context.call_conv.get_function_type(types.void, arg_types).as_pointer()
        fn = builder.inttoptr(llargs[0], llty)
        status, _ = context.call_conv.call_function(builder, fn, types.void, arg_types, vals)
        with cgutils.if_unlikely(builder, status.is_error):
            context.call_conv.return_status_propagate(builder, status)
        return context.get_dummy_value()

    return sig, codegen
