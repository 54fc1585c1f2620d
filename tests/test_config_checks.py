"""Every cross-field check of a training config runs on the composed config alone (before any data is
prepared or any network built) and names the keys."""

from __future__ import annotations

import pytest
from hydra import compose, initialize_config_dir

from minklocpp.tasks.config_checks import ConfigError, check_train_config
from tinydata import CONF


def _check(overrides: list[str]) -> None:
    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("train", overrides=overrides)
    check_train_config(cfg, overrides=overrides)


@pytest.mark.parametrize(
    "overrides, message",
    [
        (
            ["modality=cloud", "loss.alpha=0.5"],
            r"loss.alpha=0.5, loss.beta=0 give the fused head the weight 0.5, but modality=cloud",
        ),
        (["loss.alpha=0.7", "loss.beta=0.5"], r"loss.alpha \+ loss.beta must be <= 1"),
        (
            ["modality=image", "cloud_pooling=netvlad"],
            r"cloud_pooling=netvlad has no effect: the model of modality=image has no cloud branch",
        ),
        (["modality=cloud", "fusion=add"], r"fusion=add has no effect"),
        (
            ["data.loader.train_image_transform.size=[8,8]"],
            r"data.loader.train_image_transform.size=\[8, 8\]: each side must be >= 16",
        ),
        (
            ["data.loader.eval_image_transform.size=[48]"],
            r"data.loader.eval_image_transform.size must be null or \[height, width\]",
        ),
        (["data.loader.batch_size=200"], r"callbacks.batch_size.limit=160 is below data.loader.batch_size=200"),
        (["callbacks.batch_size.rate=1.0"], r"callbacks.batch_size.rate must be > 1"),
        (["data.loader.batch_size=2"], r"data.loader.batch_size must be >= 4"),
    ],
)
def test_a_cross_field_error_is_named_at_start(overrides, message):
    with pytest.raises(ConfigError, match=message):
        _check(overrides)


@pytest.mark.parametrize(
    "overrides",
    [
        [],
        ["modality=cloud"],
        ["modality=image", "data.loader.train_image_transform.size=[16,16]"],
        ["modality=cloud", "data.loader.train_image_transform.size=[8,8]"],
        ["preset=paper"],
    ],
)
def test_consistent_configs_pass(overrides):
    _check(overrides)


# each value below is checked by its own constructor (the loss, the data module, a benchmark kind), which names
# the argument; check_train_config builds them at start and the task names the full key
@pytest.mark.parametrize(
    "overrides, message",
    [
        (["loss.alpha=abc"], r"^loss.alpha must be a number, got 'abc'$"),
        (["loss.alpha=-0.1"], r"^loss.alpha must be >= 0, got -0.1$"),
        (["loss.beta=1.2"], r"^loss.beta must be <= 1, got 1.2$"),
        (
            ["loss.alpha=0.7", "loss.beta=0.5"],
            r"^loss.alpha \+ loss.beta must be <= 1 \(the fused weight is 1 - loss.alpha - loss.beta\), got 0.7 \+ "
            r"0.5$",
        ),
        (["loss.margin=0"], r"^loss.margin must be > 0, got 0$"),
        (["loss=truncated_smoothap", "loss.tau=0"], r"^loss.tau must be > 0, got 0$"),
        (
            ["loss=truncated_smoothap", "loss.positives_per_query=1.5"],
            r"^loss.positives_per_query must be an integer, got 1.5$",
        ),
        (["data.loader.batch_size=2"], r"^data.loader.batch_size must be >= 4, got 2$"),
        (["data.loader.batch_size=abc"], r"^data.loader.batch_size must be an integer, got 'abc'$"),
        (["data.loader.val_batch_size=3"], r"^data.loader.val_batch_size must be >= 4, got 3$"),
        (["data.loader.eval_batch_size=0"], r"^data.loader.eval_batch_size must be >= 1, got 0$"),
        (["data.loader.quantization_step=0"], r"^data.loader.quantization_step must be > 0, got 0$"),
        (["data.loader.max_points=0"], r"^data.loader.max_points must be >= 1 or null, got 0$"),
        (["data.loader.num_points=0"], r"^data.loader.num_points must be >= 1 or null, got 0$"),
        (["data.loader.num_workers=-1"], r"^data.loader.num_workers must be >= 0, got -1$"),
        (["data.loader.train_image_choices=0"], r"^data.loader.train_image_choices must be >= 1, got 0$"),
        (["data.loader.positives_per_place=1"], r"^data.loader.positives_per_place must be >= 2, got 1$"),
        (["data.loader.train_image_window_s=-1"], r"^data.loader.train_image_window_s must be >= 0 or null, got -1$"),
        (["data.loader.cache_mb=-1"], r"^data.loader.cache_mb must be >= 0, got -1$"),
        (
            ["data=kitti", "data.root=/nowhere", "data.benchmark.positive_radius=0"],
            r"^data.benchmark.positive_radius must be > 0, got 0$",
        ),
        (
            ["data=custom", "data.root=/nowhere", "data.benchmark.negative_radius=5"],
            r"^data.benchmark.negative_radius \(5.0\) must be >= data.benchmark.positive_radius \(10.0\)$",
        ),
        (
            ["data=custom", "data.root=/nowhere", "data/images=frames", "data.benchmark.images.max_dt_s=0"],
            r"^data.benchmark.images.max_dt_s must be > 0, got 0$",
        ),
        (
            ["data=custom", "data.root=/nowhere", "data.prepared_dir=/nowhere/prepared"],
            r"^data.benchmark.prepared_dir \(/nowhere/prepared\) lies inside data.benchmark.root \(/nowhere\)",
        ),
    ],
)
def test_a_constructor_error_names_the_full_key_at_start(overrides, message):
    with pytest.raises(ConfigError, match=message):
        _check(overrides)


def test_the_translation_names_each_parameter_once():
    from minklocpp.tasks.instantiate import config_error

    def f(alpha, beta, batch_size, val_batch_size):  # noqa: ANN001, ANN202 - a stand-in constructor
        return None

    assert (
        str(config_error("loss", ValueError("alpha + beta must be <= 1, got 2"), f))
        == "loss.alpha + loss.beta must be <= 1, got 2"
    )
    # a parameter inside a longer name, a dotted key or a config choice is left alone
    assert (
        str(config_error("x", ValueError("val_batch_size must exceed y.batch_size (data/alpha=a)"), f))
        == "x.val_batch_size must exceed y.batch_size (data/alpha=a)"
    )
    # a message that names no parameter gets the key in front; one that names the key already is kept
    assert str(config_error("x", ValueError("cannot read the file"), f)) == "x: cannot read the file"
    assert (
        str(config_error("eval.protocol", ValueError("eval.protocol.poses: no alpha here"), f))
        == "eval.protocol.poses: no alpha here"
    )


@pytest.mark.parametrize("script", ["prepare.py", "validate.py"])
def test_prepare_and_validate_name_a_benchmark_argument_by_its_full_key(script, tmp_path):
    from tinyrun import run_hydra_main

    proc = run_hydra_main(
        script,
        [
            "data=kitti",
            f"data.root={tmp_path / 'kitti'}",
            "data.benchmark.positive_radius=0",
            f"data.prepared_dir={tmp_path / 'prepared'}",
            f"hydra.run.dir={tmp_path / 'run'}",
        ],
    )
    assert proc.returncode != 0 and "data.benchmark.positive_radius must be > 0, got 0" in proc.stdout + proc.stderr
    assert not (tmp_path / "prepared").exists()


def test_an_evaluation_names_a_loader_value_by_its_full_key():
    """eval.py builds the data module after the checkpoint has set its input pipeline; its constructor's error
    comes out with the full key there."""
    from minklocpp.tasks.common import build_datamodule

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose("eval", overrides=["ckpt_path=x.ckpt", "data.loader.eval_batch_size=0"])
    with pytest.raises(ConfigError, match=r"^data.loader.eval_batch_size must be >= 1, got 0$"):
        build_datamodule(cfg)
