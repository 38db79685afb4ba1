// Fuzz target: audio files through gdpnet::audio::load_mono (libsndfile's decoders for
// WAV, AIFF, FLAC, OGG, MP3, ... chosen by the file's content, the project's checks of
// rate, channels, length and truncation, then the resampler to 16 kHz).
#include "fuzz_common.h"

#include "gdpnet/io/audio.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string& path = gdpnet::fuzz::write_scratch(data, size, ".wav");
  gdpnet::fuzz::expect_refusal("audio", [&] { (void)gdpnet::audio::load_mono(path, 16000); });
  return 0;
}
