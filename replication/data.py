"""Reading run datasets from Python: the public API (implemented in
:mod:`replication.io.dataset.read` and the modules it names; the writer is
:mod:`replication.io.dataset.write`).

==============================================  ==============================================
function                                        returns
==============================================  ==============================================
``load_episodes(path, fields, episodes)``       DataFrame: episode, xi, episode_return,
                                                avg_secrecy_rate, landed, landing_slot, steps
``load_steps(path, episodes)``                  dict of (n, N) arrays: uav_x, uav_y, eave_x,
                                                eave_y [m], action, reward, secrecy_rate; and
                                                ``episode`` (n,)
``steps_frame(steps)``                          the same as a tidy DataFrame, one row per
                                                (episode, slot)
``load_evaluations(path)``                      DataFrame: train_episode, path (the eave
                                                path's index), episode_return,
                                                avg_secrecy_rate, landed, landing_slot, steps
``evaluation_episodes(path)``                   the train_episode values of the evaluations
``load_evaluation_steps(path, train_episode)``  dict of (P, N) arrays as load_steps, ``path``
                                                (P,) eave path indices
``load_evaluation_steps_many(path, eps, n)``    several evaluations at once, first n paths
``load_flights(path, episodes, evals, n)``      load_steps and load_evaluation_steps_many at
                                                once (one replay for what the file does not
                                                store)
``load_config(path)``                           the run's :class:`~replication.config.RunConfig`
``load_qtable(path, episode=None)``             final Q (or the snapshot after ``episode``)
``run_info(path)``                              metadata dict (config, versions, counts, result)
==============================================  ==============================================

A run with two eavesdroppers (``scenario.eave_count`` = 2, D35) also has the step arrays
``eave2_x``, ``eave2_y`` (:data:`EAVE2_ARRAYS`; ``eave_x``, ``eave_y`` are eave 1's).

Every function raises :class:`DatasetError` (one line naming the file) for a missing, empty,
truncated, corrupt or foreign file. Training episodes and evaluations a file stores only as
summaries are replayed exactly from its config and seed.
"""

from __future__ import annotations

from replication.errors import DatasetError
from replication.io.dataset.format import (EAVE2_ARRAYS, EVALUATION_COLUMNS, STEP_ARRAYS,
                                           SUMMARY_COLUMNS)
from replication.io.dataset.read import (evaluation_episodes, load_config, load_episodes,
                                         load_evaluation_steps, load_evaluation_steps_many,
                                         load_evaluations, load_flights, load_qtable, load_steps,
                                         run_info, steps_frame)

__all__ = ["DatasetError", "EAVE2_ARRAYS", "EVALUATION_COLUMNS", "STEP_ARRAYS", "SUMMARY_COLUMNS",
           "evaluation_episodes", "load_config", "load_episodes", "load_evaluation_steps",
           "load_evaluation_steps_many", "load_evaluations", "load_flights", "load_qtable",
           "load_steps", "run_info", "steps_frame"]
