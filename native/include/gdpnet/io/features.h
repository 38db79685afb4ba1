// Native audio features: a log-mel front end, interpolation to the model frame rate
// and VOCA-style 16-frame windows.
//
// Feature type kLogMelType = "gdpnet-logmel40-v1" means exactly:
//   input      mono at 16000 Hz (other rates are resampled first, gdpnet/audio.h)
//   framing    25 ms Hann window (400 samples, w[i] = 0.5 - 0.5 cos(2 pi i / 400)),
//              10 ms hop (160 samples): 100 frames/s; frame j is CENTRED on sample
//              160 j (the signal is zero-padded by 200 samples on both sides), so
//              frame j sits at time j / 100 s and there are 1 + floor(n / 160) frames
//   spectrum   512-point FFT (window zero-padded 400 -> 512), power |X_k|^2 of the
//              257 bins k = 0..256 at f_k = 16000 k / 512 Hz (samples in [-1, 1])
//   mel        40 triangular filters, HTK mel m(f) = 2595 log10(1 + f / 700), 42
//              points equally spaced in mel on [80, 7600] Hz; filter b rises from
//              point b to b+1 and falls to b+2 (peak 1, continuous in f, no area
//              normalisation)
//   log        e = log(sum_k w_bk |X_k|^2 + 1e-6)
//   normalise  per utterance and band: (e - mean) / max(std, 1e-3) (population std);
//              a band that is constant over the utterance (silence) becomes zeros
// Then interpolate_rows() to the model fps and cut_windows() -> (F, 16, 40).
//
// Time convention (shared with VOCA's interpolate_features): input row j sits at
// j / in_rate seconds, output frame i at i / fps seconds; linear interpolation,
// edge values held; F = round(duration_seconds * fps).
//
// Windows (same layout as VOCA): window k holds rows k-8 .. k+7 of the (F, D) frame
// matrix, rows outside [0, F) are zero; the current frame k sits at position 8.
// Everything here is deterministic (serial, fixed order).
#pragma once

#include "gdpnet/common.h"

#include <cstdint>
#include <string>
#include <vector>

namespace gdpnet::features {

/// Type id of the native log-mel features (recorded in model files).
inline constexpr const char* kLogMelType = "gdpnet-logmel40-v1";
constexpr int kSampleRate = 16000;  ///< Hz, input of the front end
constexpr int kWinLength = 400;     ///< samples (25 ms)
constexpr int kHop = 160;           ///< samples (10 ms)
constexpr double kFrameRate = 100.0;  ///< log-mel frames per second
constexpr int kNfft = 512;
constexpr int kMels = 40;
constexpr double kFMin = 80.0;    ///< Hz
constexpr double kFMax = 7600.0;  ///< Hz
constexpr double kLogEps = 1e-6;
constexpr double kStdFloor = 1e-3;
constexpr int kWindow = 16;  ///< rows per window
constexpr int kCentre = 8;   ///< position of the current frame in a window

/// Feature windows: data (frames, window, dim) row-major.
struct Windows {
  int frames = 0;           ///< F
  int window = kWindow;     ///< 16
  int dim = 0;              ///< D
  double fps = 0.0;         ///< frame rate of the windows
  std::string feature_type; ///< e.g. kLogMelType
  AVec<float> data;         ///< (F, 16, D)
  /// Pointer to window k, row r (k < F, r < 16): D floats.
  const float* row(int k, int r) const { return data.data() + (int64_t(k) * window + r) * dim; }
};

/// Raw log-mel energies of mono x (n) at 16 kHz, before normalisation:
/// (1 + floor(n / 160), 40). Empty x gives (1, 40) of log(1e-6).
MatR<float> logmel_raw(const float* x, int64_t n);

/// Per-column normalisation in place: (v - mean) / max(std, 1e-3); constant columns
/// become 0. m is (T, D).
void normalise_columns(MatR<float>& m);

/// logmel_raw then normalise_columns: (1 + floor(n / 160), 40).
MatR<float> logmel(const float* x, int64_t n);

/// Resamples rows in time: in (n_in, D) at in_rate rows/s -> (round(duration_s * fps), D)
/// at fps, row i at time i / fps interpolated linearly between the input rows at
/// j / in_rate, edges held. n_in == 0 gives zeros. Throws InvalidArgument for
/// non-positive/non-finite rates, a negative duration, or an output over 2^31 rows.
MatR<float> interpolate_rows(const MatR<float>& in, double in_rate, double fps, double duration_s);

/// As above with VOCA's duration n_in / in_rate (e.g. DeepSpeech 50 fps logits -> 60 fps).
MatR<float> interpolate_rows(const MatR<float>& in, double in_rate, double fps);

/// Cuts frames (F, D) into windows (F, 16, D): window k row r = frame k - 8 + r, zero
/// outside [0, F). fps and feature_type are stored as given.
Windows cut_windows(const MatR<float>& frames, double fps, const std::string& feature_type);

/// Full native front end: mono samples (n) at sample_rate -> resample to 16 kHz ->
/// logmel -> interpolate_rows(100 -> fps, duration n / sample_rate) -> windows
/// (round(n / sample_rate * fps), 16, 40), feature_type kLogMelType. Silent input
/// gives all-zero windows; n == 0 gives 0 frames. Throws InvalidArgument for a
/// non-positive sample_rate or fps, or non-finite samples.
Windows logmel_windows(const std::vector<float>& samples, int sample_rate, double fps);

/// audio::decode(path) then logmel_windows. Throws FormatError as audio::decode.
Windows logmel_windows_from_file(const std::string& path, double fps);

}  // namespace gdpnet::features
