"""Pre-flight: training fails at start, listing every bad file it would read, unless skip_bad."""

from __future__ import annotations

from pathlib import Path

import pytest
from PIL import Image

from minklocpp.data.preflight import PreflightError, check_cloud_file, check_image_file
from tinydata import write_tiny_pnv
from tinyrun import run_hydra_main, tiny_overrides


def _datamodule(info: dict, tmp: Path, *extra: str):
    from hydra import compose, initialize_config_dir
    from hydra.core.hydra_config import HydraConfig

    from minklocpp.tasks.common import build_datamodule
    from tinydata import CONF

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose(
            "train", overrides=tiny_overrides(info, tmp) + [f"paths.output_dir={tmp}", *extra], return_hydra_config=True
        )
    HydraConfig.instance().set_config(cfg)
    return build_datamodule(cfg)


@pytest.fixture
def broken(tmp_path):
    """A tiny dataset, prepared, then one truncated training submap, one missing evaluation submap and
    one grayscale image that training would read."""
    info = write_tiny_pnv(tmp_path / "ds")
    dm = _datamodule(info, tmp_path / "a")
    dm.prepare_data()
    dm.setup()
    root = Path(dm.files.cloud_root)
    truncated = root / dm.train_tuples[2].rel_scan_filepath
    truncated.write_bytes(truncated.read_bytes()[:-8])
    missing = root / dm.layouts["test"].rel_path[0]
    missing.unlink()
    from minklocpp.data.datasets import Element

    gray = dm._images.candidates(Element(dm.train_tuples[5].rel_scan_filepath, (0.0, 0.0)))[0]
    Image.open(gray).convert("L").save(gray)
    return info, tmp_path, {"truncated": truncated, "missing": missing, "gray": gray}


def test_training_stops_at_start_naming_every_bad_file(broken):
    """Before: training ran until the first bad element and died mid-epoch. After: exit 1 before the
    first batch, with the list of bad files."""
    info, tmp, bad = broken
    proc = run_hydra_main(
        "train.py", tiny_overrides(info, tmp / "b", tmp / "b" / "run") + ["debug=fast_dev_run"]
    )  # in-process: a refusal
    assert proc.returncode == 1
    assert "pre-flight: 3 of the" in proc.stderr
    assert f"{bad['truncated']}: {64 * 24 - 8} bytes, expected {64 * 24} (64 points x 3 float64)" in proc.stderr
    assert f"{bad['missing']}: submap file missing" in proc.stderr
    assert f"{bad['gray']}: PNG is grayscale, 8-bit; expected 8-bit RGB" in proc.stderr
    assert "data.loader.skip_bad=true" in proc.stderr
    assert not list((tmp / "b" / "run").glob("**/*.ckpt"))


def test_with_skip_bad_the_data_module_goes_on_and_logs_them(broken, caplog):
    info, tmp, bad = broken
    dm = _datamodule(info, tmp / "c", "data.loader.skip_bad=true")
    dm.prepare_data()
    with caplog.at_level("WARNING", logger="minklocpp.data.preflight"):
        dm.setup()
    assert dm.train_tuples is not None
    assert all(str(p) in caplog.text for p in bad.values())


def test_the_data_module_raises_preflight_error_with_the_list(broken):
    info, tmp, bad = broken
    dm = _datamodule(info, tmp / "d")
    dm.prepare_data()
    with pytest.raises(PreflightError) as e:
        dm.setup()
    assert sorted(p for p, _ in e.value.bad) == sorted(str(p) for p in bad.values())


def test_file_checks(tmp_path):
    b = tmp_path / "x.bin"
    b.write_bytes(b"\0" * 24 * 10)
    assert check_cloud_file(str(b), 10) is None
    assert check_cloud_file(str(b), 4096) == "240 bytes, expected 98304 (4096 points x 3 float64)"
    assert check_cloud_file(str(b), None) is None
    b.write_bytes(b"\0" * 25)
    assert "not a non-empty whole number" in check_cloud_file(str(b), None)
    for mode, expect in (
        ("RGB", None),
        ("RGBA", "PNG is RGBA, 8-bit; expected 8-bit RGB"),
        ("P", "PNG is palette, 1-bit; expected 8-bit RGB"),
    ):
        Image.new(mode, (4, 3)).save(tmp_path / f"{mode}.png")  # PIL stores a one-colour palette image with 1 bit
        assert check_image_file(str(tmp_path / f"{mode}.png")) == expect
    Image.new("L", (4, 3)).save(tmp_path / "g.jpg")
    assert check_image_file(str(tmp_path / "g.jpg")) == "image mode is L, expected RGB"
    (tmp_path / "t.png").write_bytes(b"\x89PNG\r\n\x1a\n\0\0")
    assert check_image_file(str(tmp_path / "t.png")) == "truncated PNG header"
    assert check_image_file(str(tmp_path / "none.png")) == "image file missing"
