// Audio input of the native front end: decoding, mono mix, resampling, and the
// noise generators of the robustness tests.
//
//   decode(path)            -> libsndfile (WAV, FLAC, OGG Vorbis, ... whatever the
//                              installed libsndfile reads), float samples, channels
//                              mixed to mono by their mean: m[t] = (1/C) sum_c x[t, c]
//   resample(x, in, out)    -> libsoxr soxr_oneshot, SOXR_HQ, float32 mono;
//                              output length round(n * out / in)
//   load_mono(path, rate)   -> decode + resample to `rate` (16 kHz by default)
//
// Integer files decode to [-1, 1) (libsndfile's normalisation); float files keep
// their values. Every failure to read a file is a gdpnet::FormatError whose message
// starts with the path, then ": ", then the problem:
//   "<path>: cannot open file: <strerror(errno)>"
//   "<path>: empty file (0 bytes), contains no audio samples"
//   "<path>: not a supported audio file: <sf_strerror text>"
//   "<path>: invalid channel count <c>"  /  "<path>: absurd sample rate <r> Hz
//     (accepted 1000..768000)"
//   "<path>: contains no audio samples"   (a valid header with 0 frames)
//   "<path>: corrupt or truncated file: <libsndfile's report>"  (a read error; a
//     WAV/AIFF data chunk longer than the file; or more than 20 ms fewer frames
//     than the header promises, e.g. a cut FLAC stream)
//   "<path>: non-finite sample (NaN or Inf) at frame <i>, channel <c>"
//   "<path>: longer than <h> hours of audio (<length> h; ...)"  refused from the
//     header's frame count before any sample is decoded (a stream whose header
//     under-states its length stops at the cap while reading)
// Silent audio (all zeros) is not an error: it decodes to zeros, and the features
// of gdpnet/features.h turn it into all-zero windows.
//
// Hostile input: the decoded length is capped at kMaxSeconds of audio and read in
// chunks, so nothing is allocated from the header's claimed length beyond what the
// file's size can back (uncompressed) or the cap (compressed).
#pragma once

#include "gdpnet/common.h"

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

namespace gdpnet::audio {

/// Longest audio decode() accepts, in seconds (4 hours); a longer file is refused from its
/// header. What a file just under it costs (scripts/bench_memory.py, peak resident memory
/// of gdpnet._native.decode_audio, which also copies the 16 kHz samples to Python): 1.8 GB
/// for 16 kHz mono, 7.1 GB for 48 kHz stereo (4 B per sample of the 48 kHz mono mix, the
/// 16 kHz output and soxr's work). The feature windows of 4 h at 60 fps add 2.2 GB.
constexpr double kMaxSeconds = 4.0 * 3600.0;
/// Accepted file sample rates, Hz.
constexpr int kMinRate = 1000;
constexpr int kMaxRate = 768000;

/// A decoded file: mono samples (n), their rate in Hz and the file's channel count.
struct Decoded {
  std::vector<float> samples;  ///< (n) mono mix, mean of the channels
  int sample_rate = 0;         ///< Hz, of `samples`
  int channels = 0;            ///< channel count of the file before the mix
};

/// Decodes `path` with libsndfile and mixes it to mono. samples (n) at the file's
/// rate, n >= 1. Throws FormatError (messages in the header comment).
Decoded decode(const std::string& path);

/// Resamples mono x (n) from in_rate to out_rate Hz with libsoxr (SOXR_HQ) ->
/// (round(n * out_rate / in_rate)). Equal rates return a copy. The output is
/// trimmed or zero-padded at the end to exactly that length (soxr's own count
/// differs by at most a sample). Throws InvalidArgument for a rate <= 0 or not
/// finite, and std::runtime_error if soxr reports an error.
std::vector<float> resample(const std::vector<float>& x, double in_rate, double out_rate);

/// decode(path) then resample to target_rate: samples (round(n * target / rate)),
/// sample_rate = target_rate, channels = the file's. Throws FormatError as decode.
Decoded load_mono(const std::string& path, int target_rate = 16000);

// ---------------------------------------------------------------------------
// Noise for robustness tests. Power is the mean of x^2 over the samples; the SNR
// is 10 log10(P_signal / P_noise). The added noise is scaled so that its measured
// power over the signal's length gives the requested SNR exactly (up to float
// rounding). A silent (all-zero) or empty signal is returned unchanged.
// Deterministic for a given seed (std::mt19937_64; the Gaussian comes from
// std::normal_distribution, so it is reproducible within one standard library).
// ---------------------------------------------------------------------------

/// Mean power of x (n): (1/n) sum x^2, in double; 0 for an empty x.
double mean_power(const std::vector<float>& x);

/// x (n) + Gaussian white noise at snr_db -> (n). Throws InvalidArgument for a
/// non-finite snr_db.
std::vector<float> add_white_noise(const std::vector<float>& x, double snr_db, uint64_t seed);

/// x (n) + noise (m, looped or cut to n) scaled to snr_db -> (n). Throws
/// InvalidArgument for an empty or silent noise (when x is not silent) or a
/// non-finite snr_db.
std::vector<float> mix_noise(const std::vector<float>& x, const std::vector<float>& noise,
                             double snr_db);

/// Coloured Gaussian noise (n) with power spectral density ~ 1 / f^exponent
/// (0 white, 1 pink, 2 brown), unit mean power, zero mean. Made by FFT shaping of
/// white noise over the next power of two >= n (amplitude of bin k scaled by
/// k^(-exponent/2), DC removed), then cut to n. Throws InvalidArgument for a
/// non-finite exponent.
std::vector<float> coloured_noise(std::size_t n, double exponent, uint64_t seed);

/// Spectral exponents of the named colours.
constexpr double kWhite = 0.0;
constexpr double kPink = 1.0;
constexpr double kBrown = 2.0;

/// x (n) with impulse outliers: round(n / sample_rate * per_second) samples at
/// uniformly drawn positions (distinct) are SET to +amplitude or -amplitude (random
/// sign) -> (n). Throws InvalidArgument for sample_rate <= 0, per_second < 0 or a
/// non-finite amplitude. The count is capped at n.
std::vector<float> add_impulses(const std::vector<float>& x, int sample_rate, double per_second,
                                float amplitude, uint64_t seed);

}  // namespace gdpnet::audio
