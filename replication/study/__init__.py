"""From runs to verdicts: experiments executed, datasets reduced to tables, claims decided.

* :mod:`.parallel`: process-parallel map with a progress bar;
* :mod:`.metrics`: learning-curve blocks, the Fig. 2 behaviour test, bootstrap intervals;
* :mod:`.calibration`: the ζ, η, q0 sweep and its selection rule (D3-D5);
* :mod:`.comparison`: learners against the baselines and exact optima on common eave paths;
* :mod:`.stored_comparison`: the same, from the stored full-scale runs (``make figures``);
* :mod:`.executor`: spec-described tasks on a local pool or a Dask cluster, cached by digest;
* :mod:`.sweep`: the scenario sweep (spec, tasks, tidy table); :mod:`.sweep_section` its
  report section "Beyond Sec. IV";
* :mod:`.runs`: many runs' datasets -> tidy tables for the notebooks and the report;
* :mod:`.report`: the claims, their verdicts and the Markdown report;
* :mod:`.pipeline`: ``make figures`` step by step.
"""
