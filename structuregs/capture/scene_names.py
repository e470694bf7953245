"""Names shared by the test bed's scene builders (the room, its clutter, the hand and the lamp)."""

SCENE_PREFIX = "structuregs_scene_"  # names of the room's geoms (never part of the object)
