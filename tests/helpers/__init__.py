"""Helpers shared by test folders: a synthetic drawer capture (``synth``), joint-error checks
against a capture's ground truth (``joint_eval``), a COLMAP text/binary model writer
(``colmap_model``) and an in-process CLI runner with output-folder probes (``safety``).

Importable as ``helpers.<module>`` because pyproject's pytest configuration puts ``tests`` on
the import path (``pythonpath``)."""
