// Reading and writing safetensors files: an 8-byte little-endian header length,
// a JSON header {name: {"dtype","shape","data_offsets":[begin,end]}, "__metadata__":
// {string: string}}, then the raw little-endian tensor bytes. Only F32 tensors are
// used by GDPnet; anything else is refused with a message naming the tensor.
#pragma once

#include <cstdint>
#include <map>
#include <string>
#include <vector>

namespace gdpnet::st {

/// One float32 tensor. data.size() == product(shape).
struct Tensor {
  std::vector<int64_t> shape;
  std::vector<float> data;
};

/// A whole file: string metadata and named tensors (sorted by name).
struct File {
  std::map<std::string, std::string> metadata;
  std::map<std::string, Tensor> tensors;
};

/// Limits that keep a hostile file from causing huge allocations.
struct ReadLimits {
  uint64_t max_header_bytes = 16ull << 20;  ///< JSON header at most 16 MiB
  uint64_t max_file_bytes = 8ull << 30;     ///< refuse files above 8 GiB
  bool require_finite = true;               ///< refuse NaN/Inf values
};

/// Reads and validates `path`: header length against the file size, JSON syntax,
/// every tensor's dtype (F32), shape (non-negative, no overflow), offsets (inside the
/// data section, sized numel*4, non-overlapping, covering it), and finite values.
/// Throws gdpnet::FormatError whose message starts with the path and names the
/// problem (field, expected, found). Never crashes or over-allocates on bad input.
File read_file(const std::string& path, const ReadLimits& limits = {});

/// Parses an in-memory image of a file (same checks); `what` names it in errors.
File parse(const std::string& bytes, const std::string& what, const ReadLimits& limits = {});

/// Serialises to bytes (tensors in name order, 8-byte aligned header padded with spaces).
std::string serialize(const File& file);

/// Writes atomically: to a temporary file in the same folder, fsync, then rename over
/// `path`; a crash or error leaves any earlier file at `path` intact. Throws
/// gdpnet::FormatError on I/O failure (message names the path and errno text).
void write_file(const std::string& path, const File& file);

/// Writes `bytes` atomically to `path` (same procedure as write_file). The temporary file
/// is temp_path(path); after the rename, those left by processes no longer running (a
/// write killed midway) are removed.
void write_bytes_atomic(const std::string& path, const std::string& bytes);

/// The temporary file a write of `path` from this thread uses: `PATH.tmp.PID.TID`, so
/// that threads (and processes) saving the same path at once never share one.
std::string temp_path(const std::string& path);

}  // namespace gdpnet::st
