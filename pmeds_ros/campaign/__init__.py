"""Campaigns: one scenario flown many times over varied parameters, seeds and faults.

A campaign file (:mod:`.spec`) is expanded into flights, each flown in one process by
:mod:`pmeds_ros.flight` on a Dask cluster or here (:mod:`.run`); the table and figures are
:mod:`.run` and :mod:`.figures`; the ``campaign`` command is :mod:`.cli`.
"""
