"""Phone photos -> capture: structure-from-motion (pycolmap), automatic masks, metric scale and
gravity. ``run_sfm`` is the stage; ``structuregs sfm`` its command."""

from structuregs.sfm.stage import SfmConfig, SfmResult, is_photo_folder, run_sfm

__all__ = ["SfmConfig", "SfmResult", "is_photo_folder", "run_sfm"]
