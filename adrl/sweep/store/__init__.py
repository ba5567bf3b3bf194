"""The sweep directory and its files (no Ray).

``layout`` (where each file lives, ``sweep.json``'s spec guard, the Optuna storage, a
candidate's id on disk), ``log`` (the write-ahead log under ``log/``, the source of truth the
results table is compacted from), ``lock`` (one sweep per directory) and ``answers`` (a
finished race's ``race.json`` answer and its Optuna study, mirrors of the table).
"""
