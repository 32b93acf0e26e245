"""Part segmentation of a tool cloud at its concave creases (CPC/LCCP-style).

The pipeline follows Constrained Planar Cuts (Schoeler et al., CVPR 2015) and
its LCCP merging (Stein et al., CVPR 2014), vectorised with numpy/scipy
(far outliers are left out first, so that no grid spans their bounding box):

0. a cloud whose noise exceeds its point spacing and about half a voxel is
   flattened (each point projected on its neighbours' plane) and gets voxels
   wider than the noise;
1. a voxel grid of side ``voxel_m``: one centroid and one normal per voxel
   (normals estimated from the points of each 3x3x3 voxel block when the
   cloud has none, oriented outward by a flood fill of the outside and
   propagated across walls too thin to tell their sides);
2. supervoxels (VCCS-like): seeds on a ``seed_m`` grid, voxels clustered by
   spatial plus normal distance, then split into connected pieces;
3. the supervoxel adjacency graph and each edge's convexity from the
   normals and centroids, with LCCP's sanity criterion and a step check;
4. LCCP: segments are the components joined by convex edges;
5. cuts: a segment whose parts still leak into each other through a few
   convex edges is bisected along its spectral (Fiedler) ordering, with
   concave edges weighing little, where the cut's edges are mostly concave:
   the graph analogue of CPC's concavity-weighted planes;
6. tiny segments merge into the neighbour they share most border with;
7. on a noisy cloud (0), the borders move to where the parts' fitted
   superquadrics meet, point by point.

``segment(cloud, auto=True)`` runs stages 4-6 at several concavity
tolerances, merges each result down through 4..1 segments (weakest border
first) and keeps the candidate whose parts superquadrics explain best per
part used (on a noisy cloud: by squared closest-point misfit, with cuts of
weaker concavity among the candidates); where one part wins, a cut across
the long axis at the width profile's knee gets a try.
Everything is vectorised over points; loops run over supervoxels, segments
and candidates.

Modules: ``params`` (SegmentationParams), ``noise`` (0), ``voxels`` (1),
``graph`` (2-3), ``cuts`` (4-6), ``auto`` (the search), ``refine`` (7) and
``pipeline`` (``segment``, which runs them).
"""

from affordance_core.segmentation.params import DEFAULT_PARAMS, SegmentationParams
from affordance_core.segmentation.pipeline import MIN_POINTS, segment, segment_by_part_cost, segment_cloud

__all__ = ["DEFAULT_PARAMS", "MIN_POINTS", "SegmentationParams", "segment", "segment_by_part_cost", "segment_cloud"]
