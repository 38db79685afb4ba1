// Principal components of a large data matrix in bounded memory.
//
// The data matrix X (rows x dim) is never held whole: a RowSource callback produces
// any block of rows on demand (for GDPnet: displacements y - template computed on
// the fly from the training vertices). The dim x dim covariance is never formed.
#pragma once

#include "gdpnet/common.h"

#include <cstdint>
#include <functional>

namespace gdpnet {

/// Fills `out` (rows x dim, row-major, float32) with data rows [begin, begin + rows).
using RowSource = std::function<void(int64_t begin, int64_t rows, float* out)>;

struct PcaConfig {
  int components = 50;        ///< k, number of components wanted
  int oversample = 10;        ///< extra columns of the randomized range finder
  int power_iterations = 2;   ///< subspace iterations (accuracy on slowly decaying spectra)
  int64_t chunk_rows = 2048;  ///< rows requested from the RowSource at a time
  bool center = true;         ///< subtract the column mean (classical PCA)
  uint64_t seed = 0;          ///< seed of the random test matrix
  /// Exact path (eigen-decomposition of the smaller Gram matrix, in double) when
  /// min(rows, dim) <= this; randomized subspace iteration otherwise.
  int64_t exact_max_dim = 512;
  bool force_randomized = false;  ///< take the randomized path whatever the size (tests)
  int threads = 0;                ///< 0 = OpenMP default
};

struct PcaResult {
  MatR<float> components;   ///< (k, dim), orthonormal rows, by decreasing variance;
                            ///< sign fixed so the largest-magnitude entry is positive
  VecX<float> mean;         ///< (dim), zero when center == false
  VecX<double> singular_values;  ///< (k), of the (centred) data matrix
  bool randomized = false;  ///< which path produced it
};

/// Top-k principal components of the rows x dim matrix produced by `source`.
/// k may exceed rank or min(rows, dim): missing components are filled with
/// orthonormal directions orthogonal to the found ones (singular value 0).
/// Memory: O((rows + dim) * (k + oversample)) plus one chunk of rows.
/// Throws InvalidArgument for non-positive sizes or non-finite data.
PcaResult pca_top_components(int64_t rows, int64_t dim, const RowSource& source,
                             const PcaConfig& config = {}, const CancelFn& cancel = nullptr);

}  // namespace gdpnet
