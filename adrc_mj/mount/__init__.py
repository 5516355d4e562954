"""The MuJoCo telescope mount: the model and its parameters, the compiled batched engine (MuJoCo's C API, the
row layouts, the loop, the worker pool), the experiment's scenarios, the sampled ADR policy, the replay, the
identification from Table 3 and the linear analysis of its loop."""
