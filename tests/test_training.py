"""TrainSpec and build_configs (gdpnet.training): the one way the commands and gdpnet.train
make their configs."""
import argparse
import json

import numpy as np
import pytest

import gdpnet
from gdpnet import ablation, experiment, frontends, training

SIZES = dict(num_vertices=300, feature_dim=frontends.NATIVE.dim, num_identities=4, fps=30.0)


def _configs(train_spec, **sizes):
    mc, tc = training.build_configs(train_spec, **dict(SIZES, **sizes))
    return json.loads(mc.to_json()), json.loads(tc.to_json())


def _by_hand(variant, **fields):
    """make_configs with the given TrainConfig fields set afterwards."""
    mc, tc = gdpnet.make_configs(variant, num_vertices=300, feature_dim=frontends.NATIVE.dim, num_identities=4,
                                 feature_type=gdpnet.NATIVE_FEATURE_TYPE, fps=30.0)
    for key, value in fields.items():
        setattr(tc, key, value)
    return json.loads(mc.to_json()), json.loads(tc.to_json())


def test_spec_sets_exactly_the_fields_asked_for():
    train_spec = training.TrainSpec(variant="d", epochs=3, seed=7, threads=2, learning_rate=2e-4, lambda1=0.3,
                              constraint="huber", augment_probability=0.25, augment_copies=2,
                              absolute_eps=True, checkpoint="/tmp/ck")
    want = _by_hand("d", epochs=3, seed=7, threads=2, learning_rate=2e-4, lambda1=0.3,
                    constraint=gdpnet.parse_constraint("huber"), augment_probability=0.25, augment_copies=2,
                    adam_eps_relative=False, checkpoint_path="/tmp/ck")
    assert _configs(train_spec) == want


def test_unset_fields_keep_the_variant():
    mc, tc = _configs(training.TrainSpec(variant="f", learning_rate=0.0))
    assert (mc, tc) == _by_hand("f")  # learning rate 0: the variant's; eps relative, as by default


def test_augmentation_needs_a_front_end_that_computes_from_audio():
    on = training.TrainSpec(augment_probability=0.5, augment_copies=3)
    assert on.augments and _configs(on)[1]["augment_probability"] == 0.5 and _configs(on)[1]["augment_copies"] == 3
    for off in (training.TrainSpec(augment_probability=0.0, augment_copies=3),
                training.TrainSpec(feature_type="deepspeech", augment_probability=0.5, augment_copies=3)):
        assert not off.augments
        dim = frontends.get(off.feature_type or "native").dim
        tc = _configs(off, feature_dim=dim)[1]
        assert tc["augment_probability"] == 0.0 and tc["augment_copies"] == 1


def test_feature_type_and_width():
    mc, _ = _configs(training.TrainSpec(feature_type="deepspeech"), feature_dim=frontends.DEEPSPEECH.dim)
    assert mc["feature_type"] == "deepspeech"
    assert _configs(training.TrainSpec(feature_type="native"))[0]["feature_type"] == gdpnet.NATIVE_FEATURE_TYPE
    with pytest.raises(ValueError, match="have 29 features per row, but the 'gdpnet-logmel40-v1' front end gives 40"):
        _configs(training.TrainSpec(), feature_dim=frontends.DEEPSPEECH.dim)
    # a type no front end has is recorded as it is, at any width
    assert _configs(training.TrainSpec(feature_type="toy"), feature_dim=6)[0]["feature_type"] == "toy"
    with pytest.raises(ValueError, match="unknown training option 'bogus'"):
        _configs(training.TrainSpec(train_options={"bogus": 1}))


def test_variant_constraints_match_the_ablation_table():
    for v, (hsic, huber, _, _) in ablation.COMPONENTS.items():
        c = training.variant_constraint(v)
        assert (c in training.HSIC_CONSTRAINTS) == hsic
        assert (c == gdpnet.Constraint.HUBER) == huber


def _ablation_args(**kw):
    base = dict(epochs=2, threads=1, learning_rate=0.0, lambda1=None, augment=0.5, augment_copies=1,
                absolute_eps=False, constraint=None)
    return argparse.Namespace(**dict(base, **kw))


def test_the_ablation_replaces_only_hsic_constraints():
    base = ablation.base_spec(_ablation_args(constraint="hsic"))
    for v in "abcdef":
        train_spec = ablation.variant_spec(base, v, 4, "hsic")
        tc = _configs(train_spec)[1]
        assert train_spec.seed == 4 and tc["seed"] == 4
        if ablation.COMPONENTS[v][0]:
            assert tc["constraint"] == "hsic"
        else:
            assert tc["constraint"] == _by_hand(v)[1]["constraint"]


def test_train_command_and_ablation_agree_on_one_run():
    """The same run described by either command gives the same configs."""
    args = argparse.Namespace(variant="b", epochs=2, seed=3, threads=1, learning_rate=0.0, lambda1=0.2,
                              constraint=None, augment=0.5, augment_copies=2, absolute_eps=True,
                              checkpoint=None, resume=None)
    from_train = experiment.spec_from_args(args, frontends.NATIVE)
    from_ablation = ablation.variant_spec(ablation.base_spec(_ablation_args(
        epochs=2, threads=1, lambda1=0.2, augment_copies=2, absolute_eps=True)), "b", 3, None)
    assert _configs(from_train) == _configs(from_ablation)


def test_train_api_needs_a_known_width_or_a_type():
    data = {"features": np.zeros((4, 16, 6), np.float32)}
    with pytest.raises(ValueError, match="no front end has 6 features per row"):
        gdpnet.train(data, ["a"], "a")
