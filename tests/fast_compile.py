"""``fast_jit``: ``jax.jit`` with XLA's CPU optimisation off, for short test programs."""

import functools

import jax

# XLA options for test programs that run only a few steps: compiling with the CPU
# backend's optimisation off is about 2-4x faster (an InTO control step on the
# finger: 46 s vs 192 s), while running is up to ~6x slower (a 200-step, 3-seed iLQG
# cartpole episode: 109 s vs 17 s). So only short-running programs use it; closed-loop
# episodes and everything a user runs keep XLA's defaults. Numerics are unchanged
# (no fast-math either way), so derivative checks keep their tolerances.
FAST_COMPILE = {"xla_backend_optimization_level": 0, "xla_llvm_disable_expensive_passes": True}
fast_jit = functools.partial(jax.jit, compiler_options=FAST_COMPILE)
