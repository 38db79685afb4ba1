// Internal: moving parameter tensors and the feature normalisation between a flat
// buffer and a safetensors file. Shared by model files and training checkpoints.
#pragma once

#include "gdpnet/model/network.h"
#include "gdpnet/model/safetensors.h"

#include <string>

namespace gdpnet::detail {

/// "[a, b, c]"
std::string shape_str(const std::vector<int64_t>& shape);

/// Adds tensor `prefix + name` for every present parameter of `layout`, read from `buf`.
void put_params(st::File& f, const ParamLayout& layout, const std::string& prefix, const float* buf);

/// Copies tensor `prefix + name` of every present parameter into `buf`; FormatError
/// (message starting with `what`) when one is missing or has another shape.
void take_params(const st::File& f, const ParamLayout& layout, const std::string& prefix,
                 float* buf, const std::string& what);

/// Checks, copying nothing, that tensor `prefix + name` of every present parameter of
/// `layout` is in `f` with the layout's shape (the errors of take_params). Readers call
/// it before allocating buffers of layout.total() floats, so that a config claiming
/// huge sizes is refused by the file's real tensors instead of being allocated.
void check_params(const st::File& f, const ParamLayout& layout, const std::string& prefix,
                  const std::string& what);

/// The same for an explicit list of tensors (e.g. the MGCN's layout).
void put_params(st::File& f, const std::vector<ParamInfo>& tensors, const std::string& prefix, const float* buf);
void take_params(const st::File& f, const std::vector<ParamInfo>& tensors, const std::string& prefix,
                 float* buf, const std::string& what);

/// Metadata value `key`; FormatError "<what>: not a GDPnet <kind> (metadata '<key>' is
/// missing)" when absent. kind: "model" or "checkpoint".
const std::string& meta_field(const st::File& f, const char* key, const std::string& what,
                              const char* kind);

/// Tensors "norm.mean" and "norm.std", shape (D).
void put_norm(st::File& f, const FeatureNorm& norm);
FeatureNorm take_norm(const st::File& f, int feature_dim, const std::string& what);

}  // namespace gdpnet::detail
