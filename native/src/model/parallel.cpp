#include "gdpnet/model/parallel.h"

#include "gdpnet/common.h"

#include <omp.h>

#include <algorithm>
#include <vector>

namespace gdpnet {

namespace {
using Stride = Eigen::OuterStride<>;
template <typename T>
using BlockMap = Eigen::Map<MatR<T>, 0, Stride>;
template <typename T>
using CBlockMap = Eigen::Map<const MatR<T>, 0, Stride>;

// Below this many multiply-adds a product runs on the calling thread alone.
constexpr int64_t kParallelWork = 1 << 18;

// Parts of [0, n) for `parts` threads: boundaries on multiples of 16 elements.
struct Split {
  int64_t n;
  int parts;
  int64_t begin(int p) const {
    const int64_t step = ((n + parts - 1) / parts + 15) / 16 * 16;
    return std::min(n, int64_t(p) * step);
  }
  int64_t end(int p) const { return begin(p + 1); }
};

// Four blocks per thread, handed out dynamically: when another process takes a core, the
// threads still running pick up the blocks of the one that is waiting for the CPU.
int parts_for(int64_t work, int64_t n) {
  if (work < kParallelWork || team_size() == 1) return 1;
  return int(std::max<int64_t>(1, std::min<int64_t>(4 * team_size(), (n + 255) / 256)));
}

// Runs f(part, c0, c1) for every non-empty block of the split, one block per thread.
template <typename F>
void for_blocks(const Split& s, F&& f) {
#pragma omp parallel for num_threads(std::min(s.parts, team_size())) schedule(dynamic, 1) if (s.parts > 1)
  for (int p = 0; p < s.parts; ++p)
    if (s.end(p) > s.begin(p)) f(p, s.begin(p), s.end(p));
}
}  // namespace

int team_size() { return std::max(1, omp_get_max_threads()); }

template <typename T>
void gemm_abt_add(int64_t rows, int64_t n, int64_t k, const T* A, const T* B, T* Y, const T* bias) {
  for_blocks(Split{n, parts_for(rows * n * k, n)}, [&](int, int64_t c0, int64_t c1) {
    BlockMap<T> y(Y + c0, rows, c1 - c0, Stride(n));
    if (bias) y.rowwise() += CMapV<T>(bias + c0, c1 - c0).transpose();
    y.noalias() += CMapR<T>(A, rows, k) * CMapR<T>(B + c0 * k, c1 - c0, k).transpose();
  });
}

template <typename T>
void gemm_atb_add(int64_t rows, int64_t n, int64_t k, const T* E, const T* C, T* G) {
  for_blocks(Split{n, parts_for(rows * n * k, n)}, [&](int, int64_t c0, int64_t c1) {
    CBlockMap<T> e(E + c0, rows, c1 - c0, Stride(n));
    MapR<T>(G + c0 * k, c1 - c0, k).noalias() += e.transpose() * CMapR<T>(C, rows, k);
  });
}

template <typename T>
void gemm_ab(int64_t rows, int64_t n, int64_t k, const T* E, const T* W, T* D) {
  const Split s{n, parts_for(rows * n * k, n)};
  std::vector<MatR<T>> partial(size_t(s.parts), MatR<T>::Zero(rows, k));
  for_blocks(s, [&](int p, int64_t c0, int64_t c1) {
    CBlockMap<T> e(E + c0, rows, c1 - c0, Stride(n));
    partial[size_t(p)].noalias() += e * CMapR<T>(W + c0 * k, c1 - c0, k);
  });
  MapR<T> d(D, rows, k);
  d = partial[0];
  for (int p = 1; p < s.parts; ++p) d += partial[size_t(p)];
}

template <typename T>
void colsum_add(int64_t rows, int64_t n, const T* E, T* out) {
  for_blocks(Split{n, parts_for(rows * n * 8, n)}, [&](int, int64_t c0, int64_t c1) {
    for (int64_t r = 0; r < rows; ++r) {
      const T* e = E + r * n;
      for (int64_t j = c0; j < c1; ++j) out[j] += e[j];
    }
  });
}

template void gemm_abt_add<float>(int64_t, int64_t, int64_t, const float*, const float*, float*,
                                  const float*);
template void gemm_abt_add<double>(int64_t, int64_t, int64_t, const double*, const double*, double*,
                                   const double*);
template void gemm_atb_add<float>(int64_t, int64_t, int64_t, const float*, const float*, float*);
template void gemm_atb_add<double>(int64_t, int64_t, int64_t, const double*, const double*, double*);
template void gemm_ab<float>(int64_t, int64_t, int64_t, const float*, const float*, float*);
template void gemm_ab<double>(int64_t, int64_t, int64_t, const double*, const double*, double*);
template void colsum_add<float>(int64_t, int64_t, const float*, float*);
template void colsum_add<double>(int64_t, int64_t, const double*, double*);

}  // namespace gdpnet
