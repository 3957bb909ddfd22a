"""Deployment: ONNX export of a trained network and an ONNX Runtime back end for the planners.

- :func:`export_onnx` (:mod:`.onnx_export`): a checkpoint -> ``encoder.onnx``, ``decoder_step.onnx``
  (ParkingE2E: ``token_step.onnx``) and ``manifest.json`` in a folder (``multipark export``).
- :func:`load_ort_model` (:mod:`.ort_model`): an exported folder -> a model object with the
  ``encode`` / ``decode`` / ``generate`` interface of the torch network, run by ONNX Runtime, that
  :class:`~multipark.planner.learned.LearnedPlanner`, :class:`~multipark.planner.beam.BeamDecoder`
  and :class:`~multipark.planner.camera_planner.CameraPlanner` plan with (``runtime="onnx"``).

Both need the optional dependencies: ``pip install multipark[onnx]``.
"""

from multipark.export.onnx_export import export_onnx

__all__ = ["export_onnx"]
