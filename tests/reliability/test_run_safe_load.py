"""No code from checkpoints: every checkpoint load is weights-only; a crafted file with a pickle payload
is refused by the loader, by eval.py, by a resume and by Lightning's own load path, and its payload never runs."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from minklocpp.checkpoints import SAFE_GLOBALS, UnsafeCheckpointError, safe_load, to_plain
from minklocpp.training.checkpoint_guard import SafeCheckpointIO
from run_helpers import copy_run, failed, finished_run, refused_here, tree_digest, unfinished_run
from tinyrun import tiny_overrides


class _Payload:
    """Unpickling this creates the file ``marker`` (``open(marker, "w")``): harmless proof that code ran."""

    def __init__(self, marker: Path) -> None:
        self.marker = str(marker)

    def __reduce__(self):  # noqa: ANN204
        return (open, (self.marker, "w"))


def _crafted(path: Path, marker: Path, base: dict | None = None) -> Path:
    ckpt = dict(base or {"state_dict": {}, "epoch": 0})
    ckpt["minklocpp"] = {"model_config": _Payload(marker)}
    torch.save(ckpt, path)
    return path


def test_the_loader_refuses_a_pickle_payload_and_it_does_not_run(tmp_path):
    marker = tmp_path / "payload_ran"
    path = _crafted(tmp_path / "evil.ckpt", marker)
    with pytest.raises(UnsafeCheckpointError, match=r"evil\.ckpt: refused to load"):
        safe_load(path)
    with pytest.raises(UnsafeCheckpointError):
        SafeCheckpointIO().load_checkpoint(path)  # what trainer.fit / trainer.test(ckpt_path=...) call
    assert not marker.exists()
    # the same object through a plain pickle load would have run (the test's payload works)
    torch.load(path, weights_only=False)
    assert marker.exists()


def test_eval_refuses_a_crafted_checkpoint(tiny_pnv, tmp_path):
    marker = tmp_path / "payload_ran"
    path = _crafted(tmp_path / "evil.ckpt", marker)
    out = failed(refused_here("eval.py", tiny_overrides(tiny_pnv, tmp_path, tmp_path / "eval") + [f"ckpt_path={path}"]))
    assert f"{path}: refused to load" in out and not marker.exists()
    assert not (tmp_path / "eval" / "results.json").exists()


def test_resume_refuses_a_crafted_last_ckpt_before_lightning_loads_it(tiny_pnv, work, tmp_path):
    run_dir = copy_run(unfinished_run(tiny_pnv, work), tmp_path / "run")
    marker = tmp_path / "payload_ran"
    real = torch.load(run_dir / "checkpoints" / "last.ckpt", weights_only=True)
    _crafted(run_dir / "checkpoints" / "last.ckpt", marker, real)
    before = tree_digest(run_dir)
    out = failed(
        refused_here("train.py", tiny_overrides(tiny_pnv, work, tmp_path / "launch") + [f"ckpt_path={run_dir}"])
    )
    assert f"{run_dir.resolve() / 'checkpoints' / 'last.ckpt'}: refused to load" in out and not marker.exists()
    assert tree_digest(run_dir) == before


def test_the_suites_checkpoints_need_no_extra_globals(tiny_pnv, work, tmp_path):
    """A real checkpoint loads weights-only with the (empty) allow-list; to_plain makes numpy and
    OmegaConf values plain so that this stays true."""
    assert SAFE_GLOBALS == ()
    run_dir = finished_run(tiny_pnv, work)
    for p in (run_dir / "checkpoints").glob("*.ckpt"):
        ckpt = safe_load(p)
        assert ckpt["minklocpp"]["model_config"]["_target_"] == "minklocpp.models.minklocpp.MinkLocPP"
    from omegaconf import OmegaConf

    plain = to_plain(
        {"a": np.float64(1.5), "b": [np.int64(3)], "c": OmegaConf.create({"x": 1}), "d": Path("/x"), "t": torch.ones(1)}
    )
    torch.save(plain, tmp_path / "plain.pt")
    back = safe_load(tmp_path / "plain.pt")
    assert (
        back["a"] == 1.5
        and back["b"] == [3]
        and back["c"] == {"x": 1}
        and back["d"] == "/x"
        and type(back["a"]) is float
    )


def test_a_weights_only_checkpoint_whose_model_config_names_foreign_code_is_refused(tiny_pnv, tmp_path):
    """Plain data can still name a callable: ``{"_target_": "builtins.open", ...}`` would run when the model
    config is instantiated. It is refused before anything is built, by eval.py and by the localiser."""
    from minklocpp.checkpoints import check_model_config, load_network

    marker = tmp_path / "payload_ran"
    config = {
        "_target_": "minklocpp.models.minklocpp.MinkLocPP",
        "cloud": {"_target_": "builtins.open", "_args_": [str(marker), "w"]},
    }
    path = tmp_path / "plain.ckpt"
    torch.save({"state_dict": {}, "epoch": 0, "minklocpp": {"model_config": config}}, path)
    assert safe_load(path)["minklocpp"]["model_config"] == config  # it is a weights-only file
    with pytest.raises(UnsafeCheckpointError, match=r"plain\.ckpt: refused: .*'builtins.open' at model.cloud._target_"):
        load_network(path)
    out = failed(refused_here("eval.py", tiny_overrides(tiny_pnv, tmp_path, tmp_path / "eval") + [f"ckpt_path={path}"]))
    assert "builtins.open" in out and not marker.exists()
    check_model_config(
        {
            "_target_": "minklocpp.models.minklocpp.MinkLocPP",
            "cloud": {"_target_": "minklocpp.models.encoders.CloudEncoder"},
        },
        path,
    )
