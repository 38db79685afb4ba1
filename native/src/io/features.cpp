// Native log-mel features, interpolation and windows. See gdpnet/features.h.
#include "gdpnet/io/features.h"

#include "gdpnet/io/audio.h"

#include <unsupported/Eigen/FFT>

#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>

namespace gdpnet::features {

namespace {

constexpr double kPi = 3.14159265358979323846;

double hz_to_mel(double f) { return 2595.0 * std::log10(1.0 + f / 700.0); }
double mel_to_hz(double m) { return 700.0 * (std::pow(10.0, m / 2595.0) - 1.0); }

/// (40, 257) triangular filter bank.
const MatR<double>& mel_bank() {
  static const MatR<double> bank = [] {
    const int nb = kNfft / 2 + 1;
    MatR<double> w = MatR<double>::Zero(kMels, nb);
    double pts[kMels + 2];
    const double m0 = hz_to_mel(kFMin), m1 = hz_to_mel(kFMax);
    for (int i = 0; i < kMels + 2; ++i) pts[i] = mel_to_hz(m0 + (m1 - m0) * i / (kMels + 1));
    for (int b = 0; b < kMels; ++b) {
      const double l = pts[b], c = pts[b + 1], r = pts[b + 2];
      for (int k = 0; k < nb; ++k) {
        const double f = double(kSampleRate) * k / kNfft;
        const double v = std::min((f - l) / (c - l), (r - f) / (r - c));
        w(b, k) = std::max(0.0, v);
      }
    }
    return w;
  }();
  return bank;
}

}  // namespace

MatR<float> logmel_raw(const float* x, int64_t n) {
  require(n >= 0 && (n == 0 || x != nullptr), "logmel_raw: bad input");
  const int64_t frames = 1 + n / kHop;
  const int nb = kNfft / 2 + 1;
  const MatR<double>& bank = mel_bank();
  std::vector<double> win(kWinLength);
  for (int i = 0; i < kWinLength; ++i) win[i] = 0.5 - 0.5 * std::cos(2.0 * kPi * i / kWinLength);

  MatR<float> out(frames, kMels);
  Eigen::FFT<double> fft;
  fft.SetFlag(Eigen::FFT<double>::HalfSpectrum);
  std::vector<double> buf(kNfft, 0.0);
  std::vector<std::complex<double>> spectrum;
  VecX<double> power(nb);
  for (int64_t j = 0; j < frames; ++j) {
    const int64_t start = j * kHop - kWinLength / 2;
    for (int i = 0; i < kWinLength; ++i) {
      const int64_t s = start + i;
      buf[i] = (s >= 0 && s < n) ? double(x[s]) * win[i] : 0.0;
    }
    std::fill(buf.begin() + kWinLength, buf.end(), 0.0);
    fft.fwd(spectrum, buf);
    for (int k = 0; k < nb; ++k) power[k] = std::norm(spectrum[k]);
    for (int b = 0; b < kMels; ++b) {
      double e = 0.0;
      for (int k = 0; k < nb; ++k) e += bank(b, k) * power[k];
      out(j, b) = float(std::log(e + kLogEps));
    }
  }
  return out;
}

void normalise_columns(MatR<float>& m) {
  const int64_t T = m.rows();
  if (T == 0) return;
  for (int64_t c = 0; c < m.cols(); ++c) {
    float lo = m(0, c), hi = m(0, c);
    double s = 0.0;
    for (int64_t t = 0; t < T; ++t) {
      lo = std::min(lo, m(t, c));
      hi = std::max(hi, m(t, c));
      s += m(t, c);
    }
    if (lo == hi) {
      for (int64_t t = 0; t < T; ++t) m(t, c) = 0.0f;
      continue;
    }
    const double mean = s / double(T);
    double v = 0.0;
    for (int64_t t = 0; t < T; ++t) v += (m(t, c) - mean) * (m(t, c) - mean);
    const double sd = std::max(std::sqrt(v / double(T)), kStdFloor);
    for (int64_t t = 0; t < T; ++t) m(t, c) = float((m(t, c) - mean) / sd);
  }
}

MatR<float> logmel(const float* x, int64_t n) {
  MatR<float> m = logmel_raw(x, n);
  normalise_columns(m);
  return m;
}

MatR<float> interpolate_rows(const MatR<float>& in, double in_rate, double fps,
                             double duration_s) {
  require(std::isfinite(in_rate) && in_rate > 0, "interpolate_rows: in_rate must be positive");
  require(std::isfinite(fps) && fps > 0, "interpolate_rows: fps must be positive");
  require(std::isfinite(duration_s) && duration_s >= 0,
          "interpolate_rows: duration must be non-negative");
  const double fr = std::round(duration_s * fps);
  require(fr < double(std::numeric_limits<int>::max()), "interpolate_rows: too many frames");
  const int64_t F = int64_t(fr);
  const int64_t n = in.rows();
  MatR<float> out = MatR<float>::Zero(F, in.cols());
  if (n == 0) return out;
  for (int64_t i = 0; i < F; ++i) {
    const double pos = double(i) / fps * in_rate;  // fractional input row
    if (pos <= 0.0) {
      out.row(i) = in.row(0);
    } else if (pos >= double(n - 1)) {
      out.row(i) = in.row(n - 1);
    } else {
      const int64_t j = int64_t(std::floor(pos));
      const double a = pos - double(j);
      for (int64_t c = 0; c < in.cols(); ++c)
        out(i, c) = float((1.0 - a) * in(j, c) + a * in(j + 1, c));
    }
  }
  return out;
}

MatR<float> interpolate_rows(const MatR<float>& in, double in_rate, double fps) {
  require(std::isfinite(in_rate) && in_rate > 0, "interpolate_rows: in_rate must be positive");
  return interpolate_rows(in, in_rate, fps, double(in.rows()) / in_rate);
}

Windows cut_windows(const MatR<float>& frames, double fps, const std::string& feature_type) {
  require(frames.rows() < std::numeric_limits<int>::max() / kWindow, "cut_windows: too many frames");
  Windows w;
  w.frames = int(frames.rows());
  w.window = kWindow;
  w.dim = int(frames.cols());
  w.fps = fps;
  w.feature_type = feature_type;
  const int64_t F = w.frames, D = w.dim;
  w.data.assign(std::size_t(F * kWindow * D), 0.0f);
  for (int64_t k = 0; k < F; ++k) {
    for (int r = 0; r < kWindow; ++r) {
      const int64_t src = k - kCentre + r;
      if (src < 0 || src >= F) continue;
      float* dst = w.data.data() + (k * kWindow + r) * D;
      for (int64_t c = 0; c < D; ++c) dst[c] = frames(src, c);
    }
  }
  return w;
}

Windows logmel_windows(const std::vector<float>& samples, int sample_rate, double fps) {
  require(sample_rate > 0, "logmel_windows: sample_rate must be positive");
  require(std::isfinite(fps) && fps > 0, "logmel_windows: fps must be positive");
  for (std::size_t i = 0; i < samples.size(); ++i)
    require(std::isfinite(samples[i]),
            "logmel_windows: non-finite sample at index " + std::to_string(i));
  const double duration = double(samples.size()) / sample_rate;
  if (samples.empty()) {
    Windows w = cut_windows(MatR<float>(0, kMels), fps, kLogMelType);
    return w;
  }
  std::vector<float> x16 =
      sample_rate == kSampleRate ? samples : audio::resample(samples, sample_rate, kSampleRate);
  const MatR<float> m = logmel(x16.data(), int64_t(x16.size()));
  return cut_windows(interpolate_rows(m, kFrameRate, fps, duration), fps, kLogMelType);
}

Windows logmel_windows_from_file(const std::string& path, double fps) {
  const audio::Decoded d = audio::decode(path);
  return logmel_windows(d.samples, d.sample_rate, fps);
}

}  // namespace gdpnet::features
