// Mesh hierarchy of the MGCN geometry autoencoder (docs/spec.md §3, COMA recipe):
// repeated quadric edge collapse (OpenMesh's DecimaterT + ModQuadricT), down-sampling
// by selecting the surviving vertices, up-sampling by barycentric weights of each fine
// vertex's projection onto the nearest coarse triangle, and the rescaled normalised
// graph Laplacian of every level.
//
//   level 0 = the input mesh (N_0 vertices), level l+1 ~ N_l / factor_l vertices
//   D_l  (N_{l+1} x N_l)  one 1 per row: coarse vertex i = fine vertex kept_l[i]
//   U_l  (N_l x N_{l+1})  three weights per row (barycentric, in [0,1], sum 1)
//   L~_l (N_l x N_l)      L - I = -Deg^-1/2 A Deg^-1/2 (zero diagonal, symmetric;
//                         eigenvalues in [-1, 1]); rows of isolated vertices are zero
//
// Deterministic: the same mesh gives the same hierarchy, bit for bit.
#pragma once

#include "gdpnet/common.h"

#include <Eigen/SparseCore>

#include <vector>

namespace gdpnet::mesh {

using SparseR = Eigen::SparseMatrix<double, Eigen::RowMajor, int>;

struct HierarchyConfig {
  /// Reduction factor per level: level l+1 gets ceil(N_l / factors[l]) vertices as the
  /// decimation target (fewer are not removed when no legal collapse is left). The
  /// default gives 5023 -> 1256 -> 314 -> 79 -> 20 on FLAME.
  std::vector<double> factors{4, 4, 4, 4};
};

/// One level of the hierarchy.
struct MeshLevel {
  MatR<double> V;      ///< V  #V by 3 positions (level 0: the input; coarser: surviving vertices)
  MatR<int32_t> F;     ///< F  #F by 3 triangles of this level
  SparseR laplacian;   ///< L~  #V by #V, rescaled normalised Laplacian (see top of file)
};

struct MeshHierarchy {
  std::vector<MeshLevel> levels;      ///< levels[0] is the input mesh
  std::vector<std::vector<int32_t>> kept;  ///< kept[l] (N_{l+1}): fine index of each coarse vertex
  std::vector<SparseR> down;          ///< down[l] = D_l (N_{l+1} x N_l)
  std::vector<SparseR> up;            ///< up[l]   = U_l (N_l x N_{l+1})
  int num_levels() const { return int(levels.size()); }
  int size(int level) const { return int(levels[size_t(level)].V.rows()); }
  std::vector<int> sizes() const;
};

/// Builds the hierarchy of the triangle mesh (V #V by 3, F #F by 3, 0-based).
/// Throws InvalidArgument for bad shapes, indices out of range, non-finite positions,
/// a factor <= 1, or faces OpenMesh refuses (non-manifold, degenerate).
MeshHierarchy build_hierarchy(const MatR<double>& V, const MatR<int32_t>& F,
                              const HierarchyConfig& config = {});

/// Rebuilds a hierarchy from its parts (as stored in model files): the level-0
/// positions, every level's faces, kept[l] and the up-sampling as (N_l, 3) coarse
/// vertex indices with (N_l, 3) weights. Coarse positions are taken from level 0 by
/// following kept. Validates ranges and weights (InvalidArgument naming the level).
MeshHierarchy assemble_hierarchy(const MatR<double>& V0, const std::vector<MatR<int32_t>>& faces,
                                 const std::vector<std::vector<int32_t>>& kept,
                                 const std::vector<MatR<int32_t>>& up_index,
                                 const std::vector<MatR<double>>& up_weight);

/// L~ = -Deg^-1/2 A Deg^-1/2 of the edge graph of the triangles F on n vertices.
SparseR rescaled_laplacian(const MatR<int32_t>& F, int n);

/// Closest point of p on triangle (a, b, c) as barycentric weights (wa, wb, wc):
/// each in [0, 1], summing to 1. Degenerate triangles fall back to the closest edge.
Eigen::Vector3d closest_barycentric(const Eigen::Vector3d& p, const Eigen::Vector3d& a,
                                    const Eigen::Vector3d& b, const Eigen::Vector3d& c);

}  // namespace gdpnet::mesh
