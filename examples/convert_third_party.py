"""Re-export a third-party URDF or MJCF with convex-decomposed collisions and computed inertia.

    python examples/convert_third_party.py ../shared/assets/partnet/sapien_storage_40147/mobility.urdf

Same as `structuregs convert IN --out out/converted`.
"""

import sys
from pathlib import Path

from exporters.collision import CollisionConfig
from exporters.convert import ConvertConfig, convert

src = Path(
    sys.argv[1]
    if len(sys.argv) > 1
    else "../shared/assets/partnet/gensim2_microwave_7304/mobility.urdf"
)
out = Path("out/converted") / src.parent.name
cfg = ConvertConfig(collision=CollisionConfig(max_convex_hull=8, seed=0))
asset, written, hulls = convert(src, out, cfg, overwrite=True)
print(hulls.summary())
print("URDF:", written.urdf)
print("MJCF:", written.mjcf)
for joint in asset.movable_joints():
    print(f"{joint.name}: {joint.type} [{joint.limits.lower:.4g}, {joint.limits.upper:.4g}]")
