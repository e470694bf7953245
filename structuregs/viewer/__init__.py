"""Look at a result: the fitted Gaussians as standard 3DGS splat files (``splats``) and an
interactive page served by viser (``server``) with a slider per joint of the exported asset.

``scene`` gathers what both show from a run folder or an asset folder (pure numpy, no viser)."""
