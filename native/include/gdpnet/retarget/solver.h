// Per-frame shape-key weights that reproduce target mouth measures (mouth_measures.h):
// a bounded least-squares fit with a temporal smoothness term.
//
// Given the effect of every key on the measures, A (M x K: measure m of key k at weight
// 1), and per-frame targets b_t (T x M), the weights w_t (K per frame) minimise
//
//   sum_t rho_t [sum_m omega_m (A w_t - b_t)_m^2 + mu ||w_t||^2] + lambda sum_{t>0} ||w_t - w_{t-1}||^2
//
// (rho_t: per-frame weights, all 1 unless given: a frame of weight 10 is followed ten times
// as closely against the smoothness term, e.g. a lip seal's closure)
// subject to 0 <= w_tk <= 1: a strictly convex box-constrained QP (mu > 0), so the
// optimum is unique. Keys whose effect column is (near) zero are left out: their weights
// stay 0.
//
// Algorithm (block coordinate descent, exact in each frame):
// - Each frame's weights are solved exactly with its neighbours held: a box QP in K
//   unknowns whose data term has rank M, solved through its dual in the M multipliers by
//   a semismooth Newton method with an exact line search (src/retarget/frame_qp.h). The
//   M x M Newton matrix inverse is kept per frame and updated by rank-one steps when keys
//   join or leave the free set. Correlated keys (many keys, few measures) cost nothing
//   extra, unlike coordinate-wise updates, which need hundreds of sweeps when the columns
//   are correlated and the ridge is small.
// - Frames are swept forward then backward (symmetric Gauss-Seidel); a frame's solve
//   starts from its previous multipliers.
// - Smooth errors, which Gauss-Seidel removes slowly when lambda >> mu, are removed on
//   coarser time grids first: the problem is solved on 2x, 4x, ... fewer frames (pairs of
//   frames merged, the smoothness weight halved), coarsest first, each solution
//   interpolated as the next finer grid's start.
// - Anderson acceleration over the symmetric sweeps (a short history of sweeps combined
//   into an extrapolated point, projected onto the box and kept only when it lowers the
//   objective, src/retarget/anderson.h) cuts the number of sweeps several fold.
// The objective never increases from one sweep to the next. The stopping rule is the
// largest weight change of a symmetric sweep over all frames.
#pragma once

#include "gdpnet/common.h"

#include <vector>

namespace gdpnet::retarget {

struct SolveConfig {
  /// lambda: weight of sum_t ||w_t - w_{t-1}||^2 (>= 0; 0 solves every frame on its own).
  /// The measures are fractions of the mouth width (a wide-open jaw moves lip_gap by about
  /// 0.3), so 0.01 leaves a key that moves a measure by 0.1 or more free to follow speech
  /// (smoothed over about a frame at 60 fps) and smooths the combinations of
  /// keys that the measures hardly tell apart.
  double smoothness = 0.01;
  /// mu: weight of sum_t ||w_t||^2 (> 0): makes the optimum unique and keeps weights
  /// small where the measures do not ask for them (0.1% of a strong key's effect).
  double ridge = 1e-4;
  /// omega_m, one per measure (>= 0, not all 0); empty: all 1. A measure of weight 0 is
  /// ignored.
  std::vector<double> measure_weights;
  /// rho_t, one per frame (> 0, finite); empty: all 1.
  std::vector<double> frame_weights;
  /// Most symmetric sweeps (forward + backward) over all frames (>= 1); coarse grids
  /// get as many each.
  int max_sweeps = 200;
  /// Stop when the largest weight change of a symmetric sweep is below this (> 0).
  double tolerance = 1e-4;
  /// Sweeps combined by Anderson acceleration (0: plain sweeps).
  int acceleration_memory = 3;
  /// Solve on coarser time grids first (false: only on the frames given).
  bool multilevel = true;
  /// A key whose effect column's norm (omega-weighted) is at most this fraction of the
  /// largest column's counts as zero: its weights stay 0.
  double min_effect = 1e-6;

  /// InvalidArgument naming the first value out of range.
  void validate() const;
};

struct SolveResult {
  MatR<float> weights;      ///< T x K, every value in [0, 1]
  int sweeps = 0;           ///< symmetric sweeps over all frames
  int coarse_sweeps = 0;    ///< symmetric sweeps on the coarser grids (each 2^-level as costly)
  double objective = 0;     ///< the objective at the returned (float) weights
  bool converged = false;   ///< the last sweep changed no weight by tolerance or more
};

/// Solves the weights. effects (M x K), targets (T x M, T >= 1). Throws InvalidArgument
/// for mismatched shapes, non-finite values or a bad config; progress(sweep,
/// max_sweeps) after every sweep over all frames; cancel is polled between sweeps and
/// throws Cancelled.
SolveResult solve_weights(const MatR<double>& effects, const MatR<float>& targets, const SolveConfig& cfg,
                          const ProgressFn& progress = {}, const CancelFn& cancel = {});

/// The objective above for given weights (T x K), without the bounds.
double objective(const MatR<double>& effects, const MatR<float>& targets, const MatR<float>& weights,
                 const SolveConfig& cfg);

}  // namespace gdpnet::retarget
