// The large products of the output layer, split over the calling thread's OpenMP threads.
//
// Eigen is built with EIGEN_DONT_PARALLELIZE: its own parallel GEMM makes threads
// busy-wait on each other's packed blocks, and when another process holds a core (Blender,
// a compiler, a second test) one descheduled thread stalls the others for whole time
// slices (we measured a training step going from 9 ms to over 800 ms). Here each thread
// computes an independent block with a single-threaded Eigen GEMM and threads meet only
// at the end of the region. Every split is fixed by (sizes, thread count), so results are
// deterministic for a given thread count.
#pragma once

#include <cstdint>

namespace gdpnet {

/// Threads the calling thread's next parallel region would use (omp_get_max_threads()).
int team_size();

/// Y (rows, n) += A (rows, k) * B^T with B (n, k); all row-major. Splits n. With a
/// `bias` (n), every row of Y gets it added first, in the same pass over Y's blocks.
template <typename T>
void gemm_abt_add(int64_t rows, int64_t n, int64_t k, const T* A, const T* B, T* Y,
                  const T* bias = nullptr);

/// G (n, k) += E^T * C with E (rows, n), C (rows, k); all row-major. Splits n.
template <typename T>
void gemm_atb_add(int64_t rows, int64_t n, int64_t k, const T* E, const T* C, T* G);

/// D (rows, k) = E * W with E (rows, n), W (n, k); all row-major. Splits the sum over n
/// into one part per thread; the partial products are added in a fixed order.
template <typename T>
void gemm_ab(int64_t rows, int64_t n, int64_t k, const T* E, const T* W, T* D);

/// s (n) += column sums of E (rows, n), row-major. Splits n.
template <typename T>
void colsum_add(int64_t rows, int64_t n, const T* E, T* s);

}  // namespace gdpnet
