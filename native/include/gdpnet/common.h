// Common types of the GDPnet core: errors, matrix aliases, callbacks.
#pragma once

#include <Eigen/Core>
#include <Eigen/StdVector>

#include <cstdint>
#include <functional>
#include <stdexcept>
#include <string>
#include <vector>

namespace gdpnet {

/// Bad argument from the caller (wrong shape, out-of-range index, NaN input).
/// Arrives in Python as ValueError.
class InvalidArgument : public std::invalid_argument {
 public:
  using std::invalid_argument::invalid_argument;
};

/// A file (model, checkpoint) that cannot be read: missing, truncated, corrupted,
/// lying about its sizes or made for another configuration. Arrives in Python as
/// gdpnet.FormatError (a ValueError).
class FormatError : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// The caller's cancel callback asked to stop. Arrives in Python as gdpnet.Cancelled.
class Cancelled : public std::runtime_error {
 public:
  using std::runtime_error::runtime_error;
};

/// Row-major dynamic matrix: every buffer of the core is row-major so that
/// (B, T, C) activations and (F, N, 3) vertex arrays map onto it without copies.
template <typename T>
using MatR = Eigen::Matrix<T, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
template <typename T>
using VecX = Eigen::Matrix<T, Eigen::Dynamic, 1>;
template <typename T>
using MapR = Eigen::Map<MatR<T>>;
template <typename T>
using CMapR = Eigen::Map<const MatR<T>>;
template <typename T>
using MapV = Eigen::Map<VecX<T>>;
template <typename T>
using CMapV = Eigen::Map<const VecX<T>>;

/// A vector whose data is aligned for the widest SIMD loads (64 bytes with AVX-512).
/// Every buffer that reaches Eigen uses it: Eigen's vectorised reductions handle an
/// unaligned head with scalar code, so the rounding of a sum would otherwise depend
/// on where malloc put the buffer, and runs with the same seed could differ.
template <typename T>
using AVec = std::vector<T, Eigen::aligned_allocator<T>>;

/// Cancellation is injected: return true to stop. A null function never cancels.
using CancelFn = std::function<bool()>;

/// Progress of a long call: done out of total (frames, steps, ...). A null function is silent.
using ProgressFn = std::function<void(int64_t done, int64_t total)>;

/// Throws InvalidArgument with `what` when `ok` is false.
inline void require(bool ok, const std::string& what) {
  if (!ok) throw InvalidArgument(what);
}

}  // namespace gdpnet
