"""Algorithm 1 and its variants, model-free with respect to the eavesdropper: they never use its
walk model or the channel, only the reward and their own state. SOLVER's feasibility mask is a
known-kinematics shield (it uses the UAV's own motion, the landing point and the clock, which
its time-free state does not hold; :mod:`replication.model.feasibility`).

* :mod:`.kernel`: the one kernel factory: Algorithm 1 with every design choice of the ablation
  compiled in per structure (training episodes, optionally recording every slot; greedy
  rollouts);
* :mod:`.qrow`: the per-step helpers the kernels inline (the statistics of a Q row, the k-th of
  a set of actions, the update of Eq. (15));
* :mod:`.twin`: the same kernels run by CPython (equivalence tests, speed baseline);
* :mod:`.variant`: :class:`.variant.Variant` (every choice a field) and its presets
  :data:`.variant.PAPER` (the paper's learner), :data:`.variant.SOLVER` (the learner that
  solves problem (9): model-free with respect to the eavesdropper, with a known-kinematics
  feasibility shield) and :data:`.variant.NO_SHIELD` (the learner that learns (9b) itself,
  with no shield);
* :mod:`.train`: the one chunk driver (:func:`.train.drive`), a run of Algorithm 1 from one root
  seed with greedy evaluations (:func:`.train.train`), a variant's run
  (:func:`.train.train_variant`), greedy rollouts;
* :mod:`.learners`: the named learners compared with the baselines (variant presets).
"""
