"""Analyses of a scenario's model rather than runs of it: frequencies against speed and the
Campbell diagram (``modes``, Eqs. 54-55 linearised; the chain engines and the exact engine),
the linear state-space model A, B, C, D (``linearize``) and convergence in the number of
modes (``converge``)."""
