"""The core both worlds share: the observers (one linear core for all of them), the control law of eq. (3),
LuGre friction, the cost criteria, the paper's tables, input validation, dotted-key overrides, where parallel
work runs, and numba's decorator with its cache."""
