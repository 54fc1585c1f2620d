"""End-to-end runs of train.py / eval.py on the tiny dataset: smoke runs, overfitting one batch,
results files, 2-process DDP, and kill-and-resume equivalence."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig

from tinydata import CONF
from tinyrun import run_hydra_main, run_script, tiny_overrides


def _ok(proc) -> None:
    assert proc.returncode == 0, (
        f"exit {proc.returncode}\nSTDOUT:\n{proc.stdout[-3000:]}\nSTDERR:\n{proc.stderr[-6000:]}"
    )


def test_fast_dev_run_of_train(tiny_pnv, tmp_path):
    proc = run_script("train.py", tiny_overrides(tiny_pnv, tmp_path, tmp_path / "run") + ["debug=fast_dev_run"])
    _ok(proc)
    assert "descriptor    AR@1" in proc.stdout
    assert (tmp_path / "run" / "results.json").is_file()


def _results(run_dir: Path) -> dict:
    return json.loads((run_dir / "results.json").read_text())


def test_train_writes_results_descriptors_diagnostics_and_checkpoints(trained_run):
    tmp, run, proc = trained_run
    res = _results(run)
    for name in ("fused", "cloud", "image"):
        r = res[name]
        assert len(r["recall_at_n"]) == 25 and 0 <= r["ar1"] <= 100 and r["num_pairs"] > 0
        assert np.all(np.diff(r["recall_at_n"]) >= -1e-9)
    # the checkpoint is named relative to the run directory (which may move)
    assert res["checkpoint"] and (run / res["checkpoint"]).is_file() and "val_ar1_" in Path(res["checkpoint"]).name
    d = np.load(run / "descriptors.npz")
    assert d["fused"].shape[1] == 256 and d["cloud"].shape[1] == 128 and d["image"].shape[1] == 128
    assert d["run"].shape[0] == d["fused"].shape[0] == d["position"].shape[0] == d["is_query"].shape[0]
    # the metrics can be recomputed independently from descriptors.npz
    from minklocpp.data.layout import EvalLayout
    from minklocpp.evaluation.protocol import evaluate

    layout = EvalLayout.from_positions(d["run"], d["position"], d["is_query"], radius=25.0)
    assert evaluate(layout, d["fused"]).ar1 == pytest.approx(res["fused"]["ar1"])
    diag = json.loads((run / "diagnostics.json").read_text())
    assert len(diag["epochs"]) == 2 and set(diag["final"]["gap"]) == {"cloud", "image"}
    assert (run / "checkpoints" / "last.ckpt").is_file()
    assert "Dominating-modality diagnosis" in proc.stdout and "tensorboard --logdir" in proc.stdout
    events = list((run / "tensorboard").glob("events.out.tfevents.*"))
    assert events


def test_tensorboard_has_the_promised_scalars(trained_run):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    _, run, _ = trained_run
    ea = EventAccumulator(str(run / "tensorboard"))
    ea.Reload()
    tags = set(ea.Tags()["scalars"])
    for t in (
        "train/loss",
        "train/loss_fused",
        "train/loss_cloud",
        "train/loss_image",
        "train/batch_size",
        "train/epoch_active_fraction_cloud",
        "val/epoch_active_fraction_image",
        "val/ar1_fused",
        "val/ar1p_cloud",
        "test/ar1_fused",
        "test/ar1p_image",
        "train/gem_p_cloud",
        "lr-Adam/image",
        "lr-Adam/default",
        "diagnostics/gap_cloud",
    ):
        assert t in tags, f"{t} not logged; have {sorted(tags)[:50]}"
    assert "test/recall_at_n" in ea.Tags()["images"]
    lr = [e.value for e in ea.Scalars("lr-Adam/default")]
    assert lr[0] == pytest.approx(3e-3) and lr[-1] == pytest.approx(3e-4)  # preset=cpu's 3e-3; milestone at epoch 1
    from omegaconf import OmegaConf

    image_lr = OmegaConf.load(run / ".hydra" / "config.yaml").module.lr_overrides.image
    assert [e.value for e in ea.Scalars("lr-Adam/image")][0] == pytest.approx(image_lr)


def test_eval_reproduces_the_test_results_of_the_checkpoint(trained_run, robust_eval):
    """eval.py of the selected checkpoint (the session's run with every corruption, tests/conftest.py; the clean
    test is the same computation, test_eval_of_a_run_dir... runs eval.py without corruptions)."""
    _, run, _ = trained_run
    res = _results(run)
    ev = _results(robust_eval[0])
    for name in ("fused", "cloud", "image"):
        assert ev[name]["ar1"] == pytest.approx(res[name]["ar1"]) and ev[name]["recall_at_n"] == pytest.approx(
            res[name]["recall_at_n"]
        )


def test_eval_of_a_run_dir_uses_its_selected_checkpoint_and_input_pipeline(trained_run, tiny_pnv):
    """Given only the run directory and the dataset, eval.py tests the validation-selected checkpoint
    with the voxel size / point count / image size the model was trained with, not eval.yaml's."""
    tmp, run, _ = trained_run
    res = _results(run)
    out = tmp / "eval_rundir"
    dataset_only = [
        o
        for o in tiny_overrides(tiny_pnv, tmp, out)
        if not o.startswith(("data.loader.quantization_step", "data.loader.max_points"))
    ]
    proc = run_script("eval.py", dataset_only + [f"ckpt_path={run}"])
    _ok(proc)
    ev = _results(out)
    assert Path(ev["checkpoint"]).name == Path(res["checkpoint"]).name != "last.ckpt"
    assert "data.loader.quantization_step=0.05" in proc.stderr + proc.stdout
    assert ev["input_pipeline"]["quantization_step"] == 0.05  # what was fed, beside Hydra's saved command line
    for name in ("fused", "cloud", "image"):
        assert ev[name]["recall_at_n"] == pytest.approx(res[name]["recall_at_n"])
    # an explicit override wins over the checkpoint's pipeline (in-process: the command line ran above)
    coarse = tmp / "eval_coarse"
    proc = run_hydra_main(
        "eval.py",
        [o for o in dataset_only if not o.startswith("hydra.run.dir")]
        + [f"ckpt_path={run}", "data.loader.quantization_step=0.2", f"hydra.run.dir={coarse}"],
    )
    _ok(proc)
    same, other = np.load(out / "descriptors.npz"), np.load(coarse / "descriptors.npz")
    np.testing.assert_array_equal(same["image"], other["image"])
    assert not np.allclose(same["cloud"], other["cloud"])


def test_bad_config_values_fail_at_start_naming_the_key(tiny_pnv, tmp_path):
    proc = run_hydra_main(
        "train.py", tiny_overrides(tiny_pnv, tmp_path) + ["loss.alpha=0.7", "loss.beta=0.5"]
    )  # in-process: refusals
    assert proc.returncode != 0 and "loss.alpha + loss.beta" in proc.stderr
    proc = run_hydra_main("train.py", tiny_overrides(tiny_pnv, tmp_path) + ["data.benchmark.negative_radius=5"])
    assert proc.returncode != 0 and "negative_radius" in proc.stderr
    proc = run_hydra_main("train.py", tiny_overrides(tiny_pnv, tmp_path) + ["fusion=nonexistent"])
    assert proc.returncode != 0 and "fusion" in proc.stderr and "concat" in proc.stderr


@pytest.mark.parametrize("threads", [1, 2])
def test_overfit_one_batch(tiny_pnv, tmp_path, threads):
    """A few dozen steps on one batch, at a pinned thread count: the loss falls clearly, and no element's nearest
    neighbour is one of its negatives any more (pairs 10-50 m apart are neither, so they may be nearest).

    Batch-hard mining makes the trajectory chaotic: at a constant learning rate the last loss depended on the thread
    count and the CPU (5.61 -> 0.14 -> 1.86 at 2 threads on an AMD EPYC). The learning rate therefore anneals to zero
    (cosine) so that the last steps settle, and the criterion is the best of the last five losses."""
    from minklocpp.tasks.common import build_datamodule, build_module

    with initialize_config_dir(version_base="1.3", config_dir=str(CONF)):
        cfg = compose(
            "train",
            overrides=tiny_overrides(tiny_pnv, tmp_path)
            + [
                f"paths.output_dir={tmp_path}",
                "data.loader.batch_size=12",
                "data.loader.cloud_augment=null",
                "data.loader.batch_augment=null",
                "data.loader.train_image_transform.color_jitter=null",
                "data.loader.train_image_transform.erasing_p=0",
            ],
            return_hydra_config=True,
        )
    HydraConfig.instance().set_config(cfg)
    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        torch.manual_seed(0)
        dm = build_datamodule(cfg)
        dm.prepare_data()
        dm.setup()
        batch = next(iter(dm.train_dataloader()))
        module = build_module(cfg)
        steps = 40
        opt = torch.optim.Adam(module.net.parameters(), lr=1e-3)
        schedule = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=steps)
        losses = []
        for _ in range(steps):
            out = module.loss(module.net(batch).as_dict(), batch.positives_mask, batch.negatives_mask)
            opt.zero_grad()
            out.total.backward()
            opt.step()
            schedule.step()
            losses.append(float(out.total.detach()))
        assert min(losses[-5:]) < 0.2 * losses[0], losses
        module.net.train()
        with torch.no_grad():
            emb = module.net(batch).fused
    finally:
        torch.set_num_threads(previous)
    d = torch.cdist(emb, emb) + torch.eye(len(emb)) * 1e9
    nearest = d.argmin(dim=1)
    assert not any(batch.negatives_mask[i, nearest[i]] for i in range(len(emb)))


@pytest.mark.slow
def test_ddp_two_processes_and_gathered_metrics(tiny_pnv, tmp_path):
    run = tmp_path / "ddp"
    ddp = ["trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2", "trainer.max_epochs=1"]
    proc = run_script("train.py", tiny_overrides(tiny_pnv, tmp_path, run) + ddp, timeout=900)
    _ok(proc)
    res = _results(run)
    assert res["fused"]["num_pairs"] > 0
    # the 2-process test metric equals a single-process evaluation of the same checkpoint (in this process)
    out = tmp_path / "eval"
    ev = run_hydra_main("eval.py", tiny_overrides(tiny_pnv, tmp_path, out) + [f"ckpt_path={run / res['checkpoint']}"])
    _ok(ev)
    single = _results(out)
    for name in ("fused", "cloud", "image"):
        assert single[name]["ar1"] == pytest.approx(res[name]["ar1"])
        assert single[name]["num_queries"] == res[name]["num_queries"]


@pytest.mark.slow
def test_kill_and_resume_matches_an_uninterrupted_run(tiny_pnv, tmp_path):
    common = tiny_overrides(tiny_pnv, tmp_path) + [
        "trainer.max_epochs=3",
        "scheduler.milestones=[2]",
        "trainer.deterministic=true",
        "seed=7",
    ]
    full = tmp_path / "full"
    _ok(run_script("train.py", common + [f"hydra.run.dir={full}"]))
    part = tmp_path / "part"
    killed = run_script(
        "train.py",
        common
        + [f"hydra.run.dir={part}", "+callbacks.kill._target_=tinyrun.KillAfterEpoch", "+callbacks.kill.epoch=1"],
    )
    assert killed.returncode == -9, killed.stderr[-2000:]
    assert torch.load(part / "checkpoints" / "last.ckpt", weights_only=True)["epoch"] == 1
    assert not (part / "results.json").exists()
    # the resume in this process (its command line: tests/reliability/test_run_resume.py)
    resumed = run_hydra_main("train.py", common + [f"hydra.run.dir={tmp_path / 'resume_launch'}", f"ckpt_path={part}"])
    _ok(resumed)
    a, b = _results(full), _results(part)
    for name in ("fused", "cloud", "image"):
        assert b[name]["ar1"] == pytest.approx(a[name]["ar1"], abs=1e-9)
        assert b[name]["recall_at_n"] == pytest.approx(a[name]["recall_at_n"], abs=1e-9)
    da, db = np.load(full / "descriptors.npz"), np.load(part / "descriptors.npz")
    np.testing.assert_allclose(db["fused"], da["fused"], rtol=1e-5, atol=1e-6)
    ca = torch.load(full / "checkpoints" / "last.ckpt", weights_only=True)
    cb = torch.load(part / "checkpoints" / "last.ckpt", weights_only=True)
    assert ca["epoch"] == cb["epoch"] == 2 and ca["global_step"] == cb["global_step"] > 0
    assert ca["PlaceRecognitionDataModule"]["batch_size"] == cb["PlaceRecognitionDataModule"]["batch_size"]
    # the final weights, optimizer moments and LR schedule are those of the uninterrupted run
    for k, v in ca["state_dict"].items():
        torch.testing.assert_close(cb["state_dict"][k], v, rtol=1e-5, atol=1e-6, msg=f"weights differ at {k}")
    assert ca["lr_schedulers"] == cb["lr_schedulers"]
    sa, sb = ca["optimizer_states"][0]["state"], cb["optimizer_states"][0]["state"]
    for i in sa:
        torch.testing.assert_close(sb[i]["exp_avg"], sa[i]["exp_avg"], rtol=1e-4, atol=1e-7)
