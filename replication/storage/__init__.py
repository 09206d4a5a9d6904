"""Datasets on disk: one MCAP file per training run (protobuf schemas embedded) and its Rerun
recording.

======================  ==============================================================
module                  concern
======================  ==============================================================
:mod:`.format`          names, topics, times, cadences, column names (shared)
:mod:`.schema`          protobuf messages, built at runtime
:mod:`.wire`            numba protobuf encoder / decoder and MCAP record framing
:mod:`.writer`          ``record_run``: train and write a run (file layout documented there)
:mod:`.recorder`        the train() callbacks that encode episodes and close segments
:mod:`.mcap_writer`     the MCAP file writer (chunks, indexes, summary; its state resumable)
:mod:`.checkpoint`      interrupted runs and ``--resume``
:mod:`.runlock`         one writer per run folder at a time
:mod:`.metadata`        the ``run`` metadata record, Q-table attachments
:mod:`.mcap_file`       opening and validating a run file; chunk decoding
:mod:`.reader`          ``load_episodes``, ``load_steps``, ... (public via
                        :mod:`replication.data`)
:mod:`.replay`          exact replay of the steps a file stores only as summaries
:mod:`.rerun_scene`     Rerun entities, timelines, blueprint
:mod:`.recording`       ``.rrd`` files of a run
:mod:`.atomic`          atomic file output, digest tags of derived outputs
:mod:`.sample`          the committed sample dataset
======================  ==============================================================
"""
