"""The drivers, written once against the plants (``flexsim.model.plant``): the single link's
closed-form run (``simulate``, Eqs. 54-55, also the oracle), the open-loop driver of every
plant (``simulate_chain``), the one closed-loop driver (``closed_loop_chain``; ``closed_loop``
holds the single link's closed-form plant and control models in it), prescribed motion
(``prescribed``) and the exact engine's plants and runs (``exact_run``).  Which one a
scenario needs is decided once, in ``flexsim.system``."""
