"""Helpers shared by test folders: a synthetic drawer capture (``synth``), joint-error checks
against a capture's ground truth (``joint_eval``), a COLMAP text/binary model writer
(``colmap_model``), an in-process CLI runner with output-folder probes (``safety``) and the
inputs of seconds-long stage runs: tiny fit settings and a one-part fit (``stage_inputs``).

Importable as ``helpers.<module>`` because pyproject's pytest configuration puts ``tests`` on
the import path (``pythonpath``)."""
