// Decoding (libsndfile), resampling (libsoxr) and test noise. See gdpnet/audio.h.
#include "gdpnet/io/audio.h"

#include <sndfile.h>
#include <soxr.h>
#include <sys/stat.h>
#include <unsupported/Eigen/FFT>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <complex>
#include <cstring>
#include <memory>
#include <random>
#include <sstream>
#include <unordered_set>

namespace gdpnet::audio {

namespace {

[[noreturn]] void fail(const std::string& path, const std::string& what) {
  throw FormatError(path + ": " + what);
}

struct SndCloser {
  void operator()(SNDFILE* f) const {
    if (f) sf_close(f);
  }
};
using SndPtr = std::unique_ptr<SNDFILE, SndCloser>;

/// libsndfile's log line for a data chunk that claims more bytes than the file holds
/// ("data : 32000 (should be 15978)"), or "" when there is none. The streaming
/// placeholders 0 and 0xFFFFFFFF are not truncation.
std::string truncated_chunk_report(SNDFILE* f) {
  std::vector<char> log(16384, '\0');
  sf_command(f, SFC_GET_LOG_INFO, log.data(), int(log.size() - 1));
  std::istringstream in(std::string(log.data()));
  std::string line;
  while (std::getline(in, line)) {
    std::size_t p = line.find_first_not_of(' ');
    if (p == std::string::npos) continue;
    line = line.substr(p);
    if (line.compare(0, 4, "data") != 0 && line.compare(0, 4, "SSND") != 0) continue;
    const std::size_t c = line.find(':'), sb = line.find("(should be");
    if (c == std::string::npos || sb == std::string::npos) continue;
    const unsigned long long claimed = std::strtoull(line.c_str() + c + 1, nullptr, 10);
    const unsigned long long actual = std::strtoull(line.c_str() + sb + 10, nullptr, 10);
    if (claimed == 0 || claimed == 0xFFFFFFFFull || claimed <= actual) continue;
    return "the data chunk claims " + std::to_string(claimed) + " bytes, the file holds " +
           std::to_string(actual) + " (libsndfile: \"" + line + "\")";
  }
  return "";
}

/// The message for audio over kMaxSeconds: the limit, the length found and why.
std::string too_long(double seconds, bool at_least = false) {
  char buf[256];
  std::snprintf(buf, sizeof(buf),
                "longer than %d hours of audio (%s%.2f h; the limit bounds the memory of a decode "
                "and of the feature windows of one clip: split the file)",
                int(kMaxSeconds / 3600), at_least ? "at least " : "", seconds / 3600.0);
  return buf;
}

/// Walks the chunks of a RIFF WAVE file and the sub-chunks of each LIST chunk; throws
/// when a LIST sub-chunk runs past its LIST chunk. libsndfile 1.2.0 loops for good on such
/// a LIST/INFO chunk (a fuzzed WAV: a zero-length INFO entry followed by one claiming 4 GiB).
/// Other files, and WAV chunks libsndfile reads itself (fmt, data: a data chunk longer
/// than the file is a truncated recording, handled below), are left to libsndfile.
void check_riff_lists(const std::string& path, int64_t file_size) {
  std::FILE* fp = std::fopen(path.c_str(), "rb");
  if (!fp) return;  // sf_open reports it
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> closer(fp, &std::fclose);
  unsigned char h[12];
  if (std::fread(h, 1, 12, fp) != 12 || std::memcmp(h, "RIFF", 4) != 0 || std::memcmp(h + 8, "WAVE", 4) != 0)
    return;
  auto u32 = [](const unsigned char* b) {
    return uint32_t(b[0]) | uint32_t(b[1]) << 8 | uint32_t(b[2]) << 16 | uint32_t(b[3]) << 24;
  };
  int64_t pos = 12;
  while (pos + 8 <= file_size) {  // every step moves at least 8 bytes on
    unsigned char c[8];
    if (std::fseek(fp, long(pos), SEEK_SET) != 0 || std::fread(c, 1, 8, fp) != 8) return;
    const int64_t size = u32(c + 4);
    if (std::memcmp(c, "LIST", 4) == 0) {
      const int64_t end = pos + 8 + size;
      if (end > file_size)
        fail(path, "malformed WAV: its LIST chunk at byte " + std::to_string(pos) + " claims " +
                       std::to_string(size) + " bytes, the file holds " + std::to_string(file_size - pos - 8));
      int64_t sub = pos + 12;  // after "LIST", the size and the list type ("INFO")
      while (sub + 8 <= end) {
        if (std::fseek(fp, long(sub), SEEK_SET) != 0 || std::fread(c, 1, 8, fp) != 8) return;
        const int64_t n = u32(c + 4);
        if (sub + 8 + n > end)
          fail(path, "malformed WAV: an entry of its LIST chunk at byte " + std::to_string(sub) +
                         " claims " + std::to_string(n) + " bytes, past the end of the chunk");
        sub += 8 + n + (n & 1);
      }
    }
    if (std::memcmp(c, "data", 4) == 0) return;  // the samples: the rest is libsndfile's
    pos += 8 + size + (size & 1);
  }
}

}  // namespace

Decoded decode(const std::string& path) {
  struct stat st {};
  if (::stat(path.c_str(), &st) != 0) fail(path, std::string("cannot open file: ") + std::strerror(errno));
  if (S_ISDIR(st.st_mode)) fail(path, "cannot open file: is a directory");
  if (st.st_size == 0) fail(path, "empty file (0 bytes), contains no audio samples");
  check_riff_lists(path, int64_t(st.st_size));

  SF_INFO info;
  std::memset(&info, 0, sizeof(info));
  SndPtr f(sf_open(path.c_str(), SFM_READ, &info));
  if (!f) fail(path, std::string("not a supported audio file: ") + sf_strerror(nullptr));
  if (info.channels < 1 || info.channels > 1024)
    fail(path, "invalid channel count " + std::to_string(info.channels));
  if (info.samplerate < kMinRate || info.samplerate > kMaxRate)
    fail(path, "absurd sample rate " + std::to_string(info.samplerate) + " Hz (accepted " +
                   std::to_string(kMinRate) + ".." + std::to_string(kMaxRate) + ")");
  if (info.frames <= 0) fail(path, "contains no audio samples");

  const int C = info.channels;
  const int64_t max_frames = int64_t(kMaxSeconds * info.samplerate);
  // Refused from the header, before anything is allocated or decoded: libsndfile's frame
  // count of an uncompressed file is backed by the file's size (a data chunk longer than
  // the file is clamped to it), so a long file cannot get past this to the reading loop.
  if (int64_t(info.frames) > max_frames)
    fail(path, too_long(double(info.frames) / info.samplerate));
  // Reserve no more than the header claims, the cap, or what the file size could hold
  // at one byte per sample (compressed streams grow the vector in chunks instead).
  const int64_t by_size = int64_t(st.st_size) / C + 1;
  const int64_t reserve = std::min<int64_t>({int64_t(info.frames), max_frames, by_size});

  Decoded d;
  d.sample_rate = info.samplerate;
  d.channels = C;
  d.samples.reserve(std::size_t(std::max<int64_t>(reserve, 0)));

  constexpr sf_count_t kChunk = 16384;
  std::vector<float> buf(std::size_t(kChunk) * C);
  int64_t frame = 0;
  for (;;) {
    sf_count_t got = sf_readf_float(f.get(), buf.data(), kChunk);
    if (got <= 0) break;
    if (frame + got > max_frames)
      fail(path, too_long(double(frame + got) / info.samplerate, true));
    for (sf_count_t t = 0; t < got; ++t) {
      const float* row = buf.data() + std::size_t(t) * C;
      double s = 0.0;
      for (int c = 0; c < C; ++c) {
        if (!std::isfinite(row[c]))
          fail(path, "non-finite sample (NaN or Inf) at frame " + std::to_string(frame + t) +
                         ", channel " + std::to_string(c));
        s += row[c];
      }
      d.samples.push_back(float(s / C));
    }
    frame += got;
  }
  const int err = sf_error(f.get());
  if (err != SF_ERR_NO_ERROR)
    fail(path, std::string("corrupt or truncated file: ") + sf_strerror(f.get()));
  if (d.samples.empty()) fail(path, "corrupt or truncated file: 0 frames could be decoded");
  // Fewer frames than the header promises (a cut FLAC stream): more than 20 ms short
  // is an error (encoders' frame-count estimates may be off by a packet).
  if (int64_t(info.frames) - frame > info.samplerate / 50)
    fail(path, "corrupt or truncated file: the header promises " + std::to_string(info.frames) +
                   " frames, only " + std::to_string(frame) + " could be decoded");
  // A RIFF/AIFF data chunk longer than the file: libsndfile clamps it silently and
  // logs "data : <claimed> (should be <actual>)".
  std::string bad = truncated_chunk_report(f.get());
  if (!bad.empty()) fail(path, "corrupt or truncated file: " + bad);
  return d;
}

std::vector<float> resample(const std::vector<float>& x, double in_rate, double out_rate) {
  require(std::isfinite(in_rate) && in_rate > 0, "resample: in_rate must be positive");
  require(std::isfinite(out_rate) && out_rate > 0, "resample: out_rate must be positive");
  const std::size_t n_out = std::size_t(std::llround(double(x.size()) * out_rate / in_rate));
  if (in_rate == out_rate) return x;
  if (x.empty() || n_out == 0) return std::vector<float>(n_out, 0.0f);
  // soxr may produce a sample more than round(): give it room, then trim in place (one
  // output buffer: a long file's resampling holds the input and the output only).
  std::vector<float> out(n_out + 16, 0.0f);
  std::size_t idone = 0, odone = 0;
  const soxr_io_spec_t io = soxr_io_spec(SOXR_FLOAT32_I, SOXR_FLOAT32_I);
  const soxr_quality_spec_t q = soxr_quality_spec(SOXR_HQ, 0);
  soxr_error_t e = soxr_oneshot(in_rate, out_rate, 1, x.data(), x.size(), &idone, out.data(),
                                out.size(), &odone, &io, &q, nullptr);
  if (e) throw std::runtime_error(std::string("resample: soxr failed: ") + e);
  out.resize(n_out);  // past soxr's count odone the samples are still the zeros set above
  return out;
}

Decoded load_mono(const std::string& path, int target_rate) {
  require(target_rate > 0, "load_mono: target_rate must be positive");
  Decoded d = decode(path);
  if (d.sample_rate != target_rate) {
    d.samples = resample(d.samples, d.sample_rate, target_rate);
    d.sample_rate = target_rate;
  }
  return d;
}

// ---------------------------------------------------------------------------- noise

double mean_power(const std::vector<float>& x) {
  if (x.empty()) return 0.0;
  double s = 0.0;
  for (float v : x) s += double(v) * v;
  return s / double(x.size());
}

namespace {

/// x + g * noise where g makes the noise's measured power P_x / 10^(snr/10).
std::vector<float> add_scaled(const std::vector<float>& x, const std::vector<float>& noise,
                              double px, double snr_db) {
  const double pn = mean_power(noise);
  const double g = std::sqrt(px / std::pow(10.0, snr_db / 10.0) / pn);
  std::vector<float> y(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) y[i] = float(double(x[i]) + g * noise[i]);
  return y;
}

}  // namespace

std::vector<float> add_white_noise(const std::vector<float>& x, double snr_db, uint64_t seed) {
  require(std::isfinite(snr_db), "add_white_noise: snr_db must be finite");
  const double px = mean_power(x);
  if (px == 0.0) return x;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<float> noise(x.size());
  for (auto& v : noise) v = float(nd(rng));
  if (mean_power(noise) == 0.0) return x;
  return add_scaled(x, noise, px, snr_db);
}

std::vector<float> mix_noise(const std::vector<float>& x, const std::vector<float>& noise,
                             double snr_db) {
  require(std::isfinite(snr_db), "mix_noise: snr_db must be finite");
  const double px = mean_power(x);
  if (px == 0.0) return x;
  require(!noise.empty(), "mix_noise: the noise signal is empty");
  std::vector<float> looped(x.size());
  for (std::size_t i = 0; i < x.size(); ++i) looped[i] = noise[i % noise.size()];
  require(mean_power(looped) > 0.0, "mix_noise: the noise signal is silent");
  return add_scaled(x, looped, px, snr_db);
}

std::vector<float> coloured_noise(std::size_t n, double exponent, uint64_t seed) {
  require(std::isfinite(exponent), "coloured_noise: exponent must be finite");
  if (n == 0) return {};
  std::size_t m = 2;
  while (m < n) m *= 2;
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> nd(0.0, 1.0);
  std::vector<double> white(m);
  for (auto& v : white) v = nd(rng);
  Eigen::FFT<double> fft;
  fft.SetFlag(Eigen::FFT<double>::HalfSpectrum);
  std::vector<std::complex<double>> spectrum;
  fft.fwd(spectrum, white);
  spectrum[0] = 0.0;
  for (std::size_t k = 1; k < spectrum.size(); ++k) spectrum[k] *= std::pow(double(k), -exponent / 2.0);
  std::vector<double> shaped;
  fft.inv(shaped, spectrum);
  shaped.resize(n);
  double mean = 0.0;
  for (double v : shaped) mean += v;
  mean /= double(n);
  double p = 0.0;
  for (double& v : shaped) {
    v -= mean;
    p += v * v;
  }
  p /= double(n);
  const double g = p > 0.0 ? 1.0 / std::sqrt(p) : 0.0;
  std::vector<float> out(n);
  for (std::size_t i = 0; i < n; ++i) out[i] = float(shaped[i] * g);
  return out;
}

std::vector<float> add_impulses(const std::vector<float>& x, int sample_rate, double per_second,
                                float amplitude, uint64_t seed) {
  require(sample_rate > 0, "add_impulses: sample_rate must be positive");
  require(std::isfinite(per_second) && per_second >= 0, "add_impulses: per_second must be >= 0");
  require(std::isfinite(amplitude), "add_impulses: amplitude must be finite");
  std::vector<float> y = x;
  if (x.empty()) return y;
  const double want = std::round(double(x.size()) / sample_rate * per_second);
  const std::size_t count = std::size_t(std::min(want, double(x.size())));
  std::mt19937_64 rng(seed);
  std::unordered_set<std::size_t> used;
  if (count * 2 > x.size()) {
    // Dense: a partial Fisher-Yates shuffle of all positions.
    std::vector<std::size_t> idx(x.size());
    for (std::size_t i = 0; i < idx.size(); ++i) idx[i] = i;
    for (std::size_t i = 0; i < count; ++i) {
      std::size_t j = i + std::size_t(rng() % (idx.size() - i));
      std::swap(idx[i], idx[j]);
      y[idx[i]] = (rng() & 1) ? amplitude : -amplitude;
    }
    return y;
  }
  while (used.size() < count) {
    std::size_t p = std::size_t(rng() % x.size());
    if (!used.insert(p).second) continue;
    y[p] = (rng() & 1) ? amplitude : -amplitude;
  }
  return y;
}

}  // namespace gdpnet::audio
