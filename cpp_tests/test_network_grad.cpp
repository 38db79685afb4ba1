// Whole-model gradient checks: the training loss of a small network against central
// differences, with respect to every element of every parameter tensor.
#include "gdpnet/model/network.h"

#include "gradcheck.h"

using namespace gdpnet;
using gdpnet::testing::expect_gradient;
using gdpnet::testing::numeric_check;
using gdpnet::testing::random_vector;
using Vec = std::vector<double>;

namespace {

ModelConfig small_config(char variant, TrainConfig& tc) {
  ModelConfig c;
  c.num_vertices = 7;
  c.feature_dim = 5;
  c.num_identities = 3;
  c.filters = {4, 4, 6, 6};
  c.latent = 6;
  c.decoder_hidden = 8;
  c.num_coeffs = 6;
  apply_variant(variant, c, tc);
  return c;
}

struct Problem {
  ModelConfig cfg;
  LossOptions opt;
  FeatureNorm norm;
  Vec features, style, residual0, rhat;
  int pairs = 3;
};

Problem make_problem(char variant, Constraint override_constraint, bool use_override) {
  TrainConfig tc;
  Problem p;
  p.cfg = small_config(variant, tc);
  p.opt.constraint = use_override ? override_constraint : tc.constraint;
  const int B = 2 * p.pairs;
  p.features = random_vector(size_t(B) * 16 * p.cfg.feature_dim, 5, -2, 2);
  p.style.assign(size_t(B) * p.cfg.num_identities, 0.0);
  for (int b = 0; b < B; ++b) p.style[size_t(b * p.cfg.num_identities + b % p.cfg.num_identities)] = 1;
  p.style[1] = 0.5;  // one mixed style row
  p.style[2] = 0.5;
  p.style[0] = 0.0;
  p.residual0 = random_vector(size_t(B) * 3 * p.cfg.num_vertices, 6, -0.5, 0.5);
  p.rhat = random_vector(size_t(B) * p.cfg.latent, 7, -1.5, 1.5);
  p.norm.mean = std::vector<float>(size_t(p.cfg.feature_dim), 0.1f);
  p.norm.std = std::vector<float>(size_t(p.cfg.feature_dim), 1.5f);
  return p;
}

double eval_loss(const Network<double>& net, const Problem& p, const Vec& params, Vec* grads) {
  Activations<double> act;
  Vec res = p.residual0;
  Batch<double> b;
  b.pairs = p.pairs;
  b.features = p.features.data();
  b.style = p.style.data();
  b.residual = res.data();
  b.rhat = p.rhat.data();
  Vec scratch;
  if (!grads) {
    scratch.assign(params.size(), 0.0);
    grads = &scratch;
  }
  return net.loss_and_grad(params.data(), p.norm, b, p.opt, act, grads->data()).total;
}

void check_model(char variant, Constraint constraint, bool override_constraint) {
  Problem p = make_problem(variant, constraint, override_constraint);
  Network<double> net(p.cfg);
  Vec params(size_t(net.layout().total()));
  net.init_params(3, params.data());
  // The output layer is zero after init (the trainer puts the PCA basis there); give
  // it values so its gradient paths are exercised.
  const ParamInfo& ow = net.layout()[ParamLayout::kOutW];
  const Vec w = random_vector(size_t(ow.size), 9, -0.3, 0.3);
  std::copy(w.begin(), w.end(), params.begin() + ow.offset);
  // Fix the HSIC bandwidths: the median heuristic carries no gradient by design.
  {
    Activations<double> act;
    act.resize(p.cfg, net.layout(), 2 * p.pairs);
    net.forward_coeffs(params.data(), p.norm, 2 * p.pairs, p.features.data(), p.style.data(), act);
    p.opt.sigma_r = 1.1;
    p.opt.sigma_rhat = 1.7;
  }
  Vec grads(params.size(), 0.0);
  eval_loss(net, p, params, &grads);
  const auto f = [&](const Vec& v) { return eval_loss(net, p, v, nullptr); };
  for (int i : net.layout().present()) {
    const ParamInfo& info = net.layout()[i];
    std::vector<size_t> idx;
    for (int64_t j = 0; j < info.size; ++j) idx.push_back(size_t(info.offset + j));
    const auto report = numeric_check(f, params, grads, 1e-6, idx);
    expect_gradient(std::string("variant ") + variant + " / " + constraint_name(p.opt.constraint) +
                        " / " + info.name, report, 2e-6);
  }
}

}  // namespace

TEST(ModelGradCheck, VariantA_Voca) { check_model('a', Constraint::None, false); }
TEST(ModelGradCheck, VariantB_Hsic) { check_model('b', Constraint::None, false); }
TEST(ModelGradCheck, VariantC_Huber) { check_model('c', Constraint::None, false); }
TEST(ModelGradCheck, VariantD_HsicDense) { check_model('d', Constraint::None, false); }
TEST(ModelGradCheck, VariantE_HsicAttention) { check_model('e', Constraint::None, false); }
TEST(ModelGradCheck, VariantF_Gdpnet) { check_model('f', Constraint::None, false); }
TEST(ModelGradCheck, VariantF_NormalisedHsic) { check_model('f', Constraint::NormalizedHSIC, true); }
TEST(ModelGradCheck, VariantF_PlainHsic) { check_model('f', Constraint::HSIC, true); }
TEST(ModelGradCheck, VariantF_Huber) { check_model('f', Constraint::Huber, true); }

TEST(ParamLayout, DenseChannelsAndShapes) {
  ModelConfig c;  // paper defaults, D = 29, S = 8
  c.dense = true;
  const ParamLayout dense(c);
  EXPECT_EQ(dense.conv_in(0), 37);
  EXPECT_EQ(dense.conv_in(1), 37 + 32);
  EXPECT_EQ(dense.conv_in(2), 37 + 64);
  EXPECT_EQ(dense.conv_in(3), 37 + 128);
  EXPECT_EQ(dense.flat_dim(), 64 + 8);
  c.dense = false;
  c.attention = false;
  const ParamLayout plain(c);
  EXPECT_EQ(plain.conv_in(1), 32);
  EXPECT_EQ(plain.conv_in(3), 64);
  EXPECT_EQ(plain[ParamLayout::kAtt1W].size, 0);
  EXPECT_EQ(plain[ParamLayout::kOutW].shape, (std::vector<int64_t>{3 * 5023, 50}));
}
