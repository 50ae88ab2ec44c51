"""The compiled torque profiles under their former name, for ``flexsim.model.single_link_numba``
(issue 26 edits it; its imports move to ``flexsim.model.profiles_numba`` there, and this module
goes).  Defined in ``flexsim.model.profiles_numba``."""

from flexsim.model.profiles_numba import (  # noqa: F401
    KIND_NONE,
    KIND_TABLE,
    KINDS,
    interp,
    shape,
    torque,
)
