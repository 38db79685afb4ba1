// Phoneme-to-articulation targets and coarticulated tracks from real espeak-ng timing.
#include "gdpnet/synth/articulation.h"

#include <gtest/gtest.h>

using namespace gdpnet;
using namespace gdpnet::articulation;

TEST(Articulation, SegmentsAndTargets) {
  EXPECT_EQ(split_segments("aɪ"), (std::vector<std::string>{"a", "ɪ"}));
  EXPECT_EQ(split_segments("tʃ"), (std::vector<std::string>{"tʃ"}));
  EXPECT_EQ(split_segments("iː"), (std::vector<std::string>{"i"}));
  bool known = false;
  EXPECT_EQ(segment_target("m", &known)[kClose], 1.0f);
  EXPECT_TRUE(known);
  EXPECT_EQ(segment_target("f")[kTuck], 1.0f);
  EXPECT_GT(segment_target("ɑ")[kJaw], 0.9f);
  EXPECT_GT(segment_target("u")[kRound], 0.9f);
  EXPECT_GT(segment_target("i")[kSpread], 0.8f);
  segment_target("☃", &known);
  EXPECT_FALSE(known);
}

TEST(Articulation, TrackFollowsRealSpeech) {
  // Bilabials close the lips, open vowels open the jaw, labiodentals tuck, at espeak-ng's times.
  const speech::Utterance u = speech::synthesize("Papa made five big maps of Panama.");
  const double fps = 60;
  const MatR<float> tr = track(u.phonemes, u.duration_s(), fps);
  ASSERT_EQ(tr.rows(), int64_t(std::llround(u.duration_s() * fps)));
  const Coarticulation co;
  int bilabials = 0, opens = 0, labiodentals = 0;
  for (size_t i = 0; i + 1 < u.phonemes.size(); ++i) {
    const auto& p = u.phonemes[i];
    const double mid = 0.5 * (p.start_s + u.phonemes[i + 1].start_s) - co.anticipation_s;
    const int64_t f = std::clamp<int64_t>(std::llround(mid * fps), 0, tr.rows() - 1);
    if (u.phonemes[i + 1].start_s - p.start_s < 0.04) continue;  // too short to reach a target
    if (p.ipa == "m" || p.ipa == "p" || p.ipa == "b") {
      // The lips shut while the closure sounds: /m/'s murmur, the silence before the /p b/
      // burst that espeak-ng's event marks.
      const double c = p.ipa == "m" ? 0.5 * (p.start_s + u.phonemes[i + 1].start_s)
                                    : p.start_s - 0.5 * co.stop_closure_s;
      const int64_t fc = std::clamp<int64_t>(std::llround(c * fps), 0, tr.rows() - 1);
      EXPECT_GT(tr(fc, kClose), 0.7f) << p.ipa << " at " << p.start_s;
      EXPECT_LT(tr(f, kJaw), 0.4f) << p.ipa << " at " << p.start_s;
      ++bilabials;
    } else if (p.ipa == "ɑː" || p.ipa == "æ" || p.ipa == "ɑ" || p.ipa == "a") {
      EXPECT_GT(tr(f, kJaw), 0.5f) << p.ipa << " at " << p.start_s;
      EXPECT_LT(tr(f, kClose), 0.3f) << p.ipa << " at " << p.start_s;
      ++opens;
    } else if (p.ipa == "f" || p.ipa == "v") {
      EXPECT_GT(tr(f, kTuck), 0.6f) << p.ipa << " at " << p.start_s;
      ++labiodentals;
    }
  }
  EXPECT_GE(bilabials, 4);
  EXPECT_GE(opens, 3);
  EXPECT_GE(labiodentals, 1);
  // Everything in [0, 1]; with no phonemes the mouth stays at rest.
  EXPECT_EQ(track({}, 1.0, fps).maxCoeff(), 0.0f);
  EXPECT_GE(tr.minCoeff(), 0.0f);
  EXPECT_LE(tr.maxCoeff(), 1.0f);
}

TEST(Articulation, StyleGainsAndFrameRates) {
  const speech::Utterance u = speech::synthesize("Bob is on a boat.");
  Style loud;
  loud.gain[kJaw] = 1.4f;
  const MatR<float> a = track(u.phonemes, u.duration_s(), 30), b = track(u.phonemes, u.duration_s(), 30, loud);
  EXPECT_GT(b.col(kJaw).sum(), a.col(kJaw).sum() * 1.2f);
  for (double fps : {24.0, 25.0, 30000.0 / 1001.0, 60.0})
    EXPECT_EQ(track(u.phonemes, u.duration_s(), fps).rows(), int64_t(std::llround(u.duration_s() * fps)));
  EXPECT_THROW(track(u.phonemes, u.duration_s(), 0.0), InvalidArgument);
}

TEST(Articulation, LipsCloseWhileTheClosureSoundsAndPartAtTheRelease) {
  // /a p a/ with the stop's event at its release (espeak-ng) and at its closure (festival,
  // flite): either way the lips are shut over the silence and open 20 ms after the burst.
  const double burst = 0.5;
  for (const bool at_release : {true, false}) {
    Coarticulation co;
    co.stops_at_release = at_release;
    const double closure = at_release ? burst : burst - co.stop_closure_s;
    const std::vector<speech::PhonemeEvent> ev = {
        {"a", 0.2, false}, {"p", closure, false}, {"a", at_release ? burst + 0.03 : burst, false}};
    const double fps = 1000;
    const MatR<float> tr = track(ev, 1.0, fps, {}, co);
    auto at = [&](double t) { return tr(int64_t(std::llround(t * fps)), kClose); };
    EXPECT_GT(at(burst - 0.03), 0.9f) << at_release;  // the silence
    EXPECT_GT(at(burst - 0.01), 0.75f) << at_release;
    EXPECT_LT(at(burst + 0.02), 0.2f) << at_release;  // after the burst
    EXPECT_LT(at(burst - co.stop_closure_s - 0.04), 0.2f) << at_release;  // before the closure
  }
  // /m/: shut over the murmur, whatever the stop convention.
  const std::vector<speech::PhonemeEvent> m = {{"a", 0.2, false}, {"m", 0.4, false}, {"a", 0.5, false}};
  const MatR<float> tr = track(m, 1.0, 1000);
  EXPECT_GT(tr(410, kClose), 0.9f);
  EXPECT_GT(tr(490, kClose), 0.6f);
  EXPECT_LT(tr(520, kClose), 0.2f);
  EXPECT_LT(tr(370, kClose), 0.2f);
}
