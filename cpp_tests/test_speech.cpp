// espeak-ng synthesis: audio, phoneme timing, voices, errors.
#include "gdpnet/common.h"
#include "gdpnet/synth/speech.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>

using namespace gdpnet;
using namespace gdpnet::speech;

namespace {
bool has(const Utterance& u, const std::string& ipa) {
  return std::any_of(u.phonemes.begin(), u.phonemes.end(), [&](const PhonemeEvent& p) { return p.ipa == ipa; });
}
}  // namespace

TEST(Speech, AudioAndOrderedPhonemeEvents) {
  const Utterance u = synthesize("Hello world, my mother made maps.");
  EXPECT_EQ(u.sample_rate, 22050);
  EXPECT_GT(u.duration_s(), 1.0);
  EXPECT_LT(u.duration_s(), 6.0);
  ASSERT_GT(u.phonemes.size(), 15u);
  for (size_t i = 1; i < u.phonemes.size(); ++i) EXPECT_LE(u.phonemes[i - 1].start_s, u.phonemes[i].start_s);
  EXPECT_LE(u.phonemes.back().start_s, u.duration_s());
  EXPECT_TRUE(has(u, "h"));
  EXPECT_TRUE(has(u, "m"));
  EXPECT_TRUE(has(u, "p"));
  double peak = 0;
  for (float s : u.samples) peak = std::max(peak, double(std::abs(s)));
  EXPECT_GT(peak, 0.05);
  EXPECT_LE(peak, 1.0);
}

TEST(Speech, PhonemeTimesMatchTheSound) {
  // "mama" : the audio around the first /m/ start is quieter than around the /a/ after it.
  const Utterance u = synthesize("mama mama");
  ASSERT_TRUE(has(u, "m"));
  EXPECT_GT(u.words.size(), 0u);
  auto energy = [&](double t0, double t1) {
    const int64_t a = int64_t(t0 * u.sample_rate), b = std::min<int64_t>(int64_t(t1 * u.sample_rate), int64_t(u.samples.size()));
    double e = 0;
    for (int64_t i = std::max<int64_t>(a, 0); i < b; ++i) e += double(u.samples[size_t(i)]) * u.samples[size_t(i)];
    return e / std::max<int64_t>(1, b - a);
  };
  const auto it = std::find_if(u.phonemes.begin(), u.phonemes.end(), [](const PhonemeEvent& p) { return p.ipa == "m"; });
  ASSERT_NE(it + 1, u.phonemes.end());
  const double m0 = it->start_s, a0 = (it + 1)->start_s;
  EXPECT_LT(energy(m0, a0), energy(a0, a0 + 0.08));
}

TEST(Speech, DeterministicAndVoicesDiffer) {
  Voice v;
  v.variant = "m3";
  const Utterance a = synthesize("The quick brown fox.", v), b = synthesize("The quick brown fox.", v);
  EXPECT_EQ(a.samples, b.samples);
  Voice w = v;
  w.pitch = 80;
  w.rate_wpm = 200;
  const Utterance c = synthesize("The quick brown fox.", w);
  EXPECT_NE(a.samples.size(), c.samples.size());
  Voice de;
  de.language = "de";
  EXPECT_GT(synthesize("Guten Morgen", de).phonemes.size(), 5u);
}

TEST(Speech, BadInputIsRefused) {
  EXPECT_THROW(synthesize("   "), InvalidArgument);
  Voice v;
  v.language = "xx-nonexistent";
  EXPECT_THROW(synthesize("hello", v), InvalidArgument);
  Voice r;
  r.rate_wpm = 5;
  EXPECT_THROW(synthesize("hello", r), InvalidArgument);
}
