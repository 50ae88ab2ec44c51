"""Reference implementations the production code does not use: each engine's numbers are
checked against one of these (issue 22: oracles live with the tests, not in ``flexsim``)."""
