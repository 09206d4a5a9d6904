"""Algorithm 1 and its variants, model-free: they see only the reward and their own state.

* :mod:`.kernel`: the numba kernels (training episodes, greedy rollouts) over grouped arguments;
* :mod:`.twin`: the same kernels run by CPython (equivalence tests, speed baseline);
* :mod:`.train`: a run, driven chunk by chunk from one root seed, with greedy evaluations;
* :mod:`.learners`: the learner variants compared with the baselines;
* :mod:`.general`, :mod:`.variant`: the generalised learner of the ablation (every design
  choice a parameter) and :data:`.variant.SOLVER`, the learner that solves problem (9).
"""
