"""What TensorBoard shows of a run (minklocpp/training/views.py), read with TensorBoard's own readers: the
HPARAMS plugin data (hyperparameters and metric names, once per run, also after a resume), the gallery and
map images, the embedding projector's config and sprite; and a real ``tensorboard --logdir`` on a tiny
multirun answering its HTTP data API."""

from __future__ import annotations

import json
import math
import os
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import numpy as np
import pytest
from omegaconf import OmegaConf
from PIL import Image

from minklocpp.reporting.gallery import GalleryGeometry
from minklocpp.reporting.maps import PANEL_PX
from minklocpp.training.views import hparam_metric_tags
from tinyrun import run_hydra_main, run_script, tiny_overrides

HPARAM_KEYS = {
    "preset",
    "experiment",
    "data",
    "modality",
    "cloud_backbone",
    "cloud_pooling",
    "image_pooling",
    "fusion",
    "modality_dropout",
    "loss",
    "alpha",
    "beta",
    "points",
    "max_points",
    "voxel",
    "image_size",
    "lr",
    "lr_image",
    "batch_size",
    "epochs",
    "seed",
}
START_TAG, END_TAG = "_hparams_/session_start_info", "_hparams_/session_end_info"
EXPERIMENT_TAG = "_hparams_/experiment"


def _ok(proc) -> None:
    assert proc.returncode == 0, (
        f"exit {proc.returncode}\nSTDOUT:\n{proc.stdout[-3000:]}\nSTDERR:\n{proc.stderr[-6000:]}"
    )


def _accumulator(run: Path):
    from tensorboard.backend.event_processing.event_accumulator import EventAccumulator

    ea = EventAccumulator(str(run / "tensorboard"), size_guidance={"images": 0, "scalars": 0})
    ea.Reload()
    return ea


def _hparams(ea) -> tuple[dict, list[str], dict]:
    """(hyperparameters of the session, metric tags of the experiment, every hparams tag -> content)."""
    from tensorboard.plugins.hparams import metadata

    content = ea.PluginTagToContent(metadata.PLUGIN_NAME)
    start = metadata.parse_session_start_info_plugin_data(content[START_TAG])
    experiment = metadata.parse_experiment_plugin_data(content[EXPERIMENT_TAG])
    values = {k: (v.string_value if v.HasField("string_value") else v.number_value) for k, v in start.hparams.items()}
    assert {h.name for h in experiment.hparam_infos} == set(values)
    return values, [m.name.tag for m in experiment.metric_infos], content


def _start_events(run: Path) -> int:
    """How many session-start summaries all event files of the run hold (TensorBoard's event file loader)."""
    from tensorboard.backend.event_processing.event_file_loader import EventFileLoader

    n = 0
    for f in sorted((run / "tensorboard").glob("events.out.tfevents.*")):
        for event in EventFileLoader(str(f)).Load():
            n += sum(v.tag == START_TAG for v in event.summary.value)
    return n


# --------------------------------------------------------------------------- the shared tiny run (conftest)


def test_hparams_of_a_run_name_its_config_and_its_final_metrics(trained_run):
    _, run, _ = trained_run
    ea = _accumulator(run)
    values, metrics, content = _hparams(ea)
    assert set(values) == HPARAM_KEYS
    cfg = OmegaConf.load(run / ".hydra" / "config.yaml")
    assert values["alpha"] == pytest.approx(cfg.loss.alpha) and values["beta"] == pytest.approx(cfg.loss.beta)
    assert values["seed"] == cfg.seed and values["voxel"] == pytest.approx(cfg.data.loader.quantization_step)
    assert values["lr"] == pytest.approx(cfg.optimizer.lr) and values["epochs"] == 2
    assert values["preset"] == "cpu" and values["modality"] == "multimodal" and values["fusion"] == "concat"
    assert values["cloud_pooling"] == "gem" and values["max_points"] == "null" and values["experiment"] == "null"
    assert metrics == hparam_metric_tags()
    assert END_TAG in content  # the session finished
    # every declared metric of this model is a scalar of the run, with the value results.json holds
    scalars = set(ea.Tags()["scalars"])
    res = json.loads((run / "results.json").read_text())
    for head in ("fused", "cloud", "image"):
        for m in ("ar1", "ar1p"):
            assert f"val/{m}_{head}" in scalars
            assert ea.Scalars(f"test/{m}_{head}")[-1].value == pytest.approx(res[head][m], abs=1e-3)
    diag = json.loads((run / "diagnostics.json").read_text())
    code = {"cloud": -1.0, None: 0.0, "image": 1.0}[diag["final"]["dominating"]]
    assert ea.Scalars("diagnostics/dominating")[-1].value == code
    assert _start_events(run) == 1


def test_test_set_gallery_map_and_projector(trained_run):
    _, run, _ = trained_run
    ea = _accumulator(run)
    images = ea.Tags()["images"]
    gallery = sorted(t for t in images if t.startswith("gallery/test/"))
    assert gallery == [f"gallery/test/q{i:02d}" for i in range(8)]
    assert not [t for t in images if t.startswith("gallery/val/")]  # every 5 epochs by default: none in 2
    (event,) = ea.Images("gallery/test/q00")
    assert (event.width, event.height) == GalleryGeometry().size(3, 5, camera=True)
    (event,) = ea.Images("maps/test")
    assert (event.width, event.height) == (PANEL_PX[0] * 3, PANEL_PX[1])
    # the projector: one embedding per head, its tensors the test descriptors, a sprite and metadata each
    from google.protobuf import text_format
    from tensorboard.plugins.projector.projector_config_pb2 import ProjectorConfig

    config = text_format.Parse((run / "tensorboard" / "projector_config.pbtxt").read_text(), ProjectorConfig())
    desc = np.load(run / "descriptors.npz")
    n = len(desc["run"])
    assert [e.tensor_name.split(":")[0] for e in config.embeddings] == ["fused", "cloud", "image"]
    for e in config.embeddings:
        head = e.tensor_name.split(":")[0]
        base = run / "tensorboard"
        tensors = np.loadtxt(base / e.tensor_path, delimiter="\t", ndmin=2)
        np.testing.assert_allclose(tensors, desc[head], rtol=1e-5, atol=1e-6)
        rows = (base / e.metadata_path).read_text().splitlines()
        assert rows[0].split("\t") == ["run", "role", "place", "northing", "easting", "top1", "file"]
        assert len(rows) == n + 1
        first = rows[1].split("\t")
        assert first[0] == str(desc["run"][0]) and first[1] == ("query" if desc["is_query"][0] else "database")
        assert list(e.sprite.single_image_dim) == [32, 32]
        with Image.open(base / e.sprite.image_path) as im:
            side = math.ceil(math.sqrt(n)) * 32
            assert im.size == (side, side)


# --------------------------------------------------------------------------- a multirun and a resumed run


@pytest.fixture(scope="module")
def tb_runs(tiny_pnv, tmp_path_factory):
    """A 2-job multirun of 2 epochs (a validation gallery of 3 queries every epoch) whose second job is killed in
    its second epoch and then resumed: ``+callbacks.kill.epoch=5,0`` (job 0 is never killed) with the seed tied
    to it, so the two rows differ in a hyperparameter."""
    tmp = tmp_path_factory.mktemp("tensorboard")
    views = [
        "callbacks.views.gallery_every_n_epochs=1",
        "callbacks.views.gallery_queries=3",
        "callbacks.views.test_gallery_queries=2",
        "callbacks.views.projector=false",
    ]
    sweep = tmp / "multirun"
    common = tiny_overrides(tiny_pnv, tmp) + views + ["trainer.max_epochs=2", "scheduler.milestones=[1]"]
    sweep_args = [
        "-m",
        "+callbacks.kill._target_=tinyrun.KillAfterEpoch",
        "+callbacks.kill.epoch=5,0",
        "seed=${callbacks.kill.epoch}",
        f"hydra.sweep.dir={sweep}",
    ]
    killed = run_script("train.py", sweep_args + common, timeout=900)
    assert killed.returncode == -9, killed.stderr[-3000:]
    assert (sweep / "0" / "results.json").is_file() and not (sweep / "1" / "results.json").exists()
    # the resume in this process (its command line: tests/reliability/test_run_resume.py)
    _ok(run_hydra_main("train.py", common + [f"hydra.run.dir={tmp / 'resume_launch'}", f"ckpt_path={sweep / '1'}"]))
    return sweep


@pytest.mark.slow
def test_a_resumed_run_keeps_one_hparams_row(tb_runs):
    from tensorboard.backend.event_processing.event_multiplexer import EventMultiplexer

    part = tb_runs / "1"
    assert len(list((part / "tensorboard").glob("events.out.tfevents.*"))) >= 2  # the killed process's and the resumed
    assert _start_events(part) == 1
    mux = EventMultiplexer()
    mux.AddRunsFromDirectory(str(tb_runs))
    mux.Reload()
    sessions = sorted(run for run, tags in mux.PluginRunToTagToContent("hparams").items() if START_TAG in tags)
    assert sessions == ["0/tensorboard", "1/tensorboard"]
    values, _, content = _hparams(mux.GetAccumulator("1/tensorboard"))
    assert values["seed"] == 0 and values["epochs"] == 2 and END_TAG in content


@pytest.mark.slow
def test_validation_galleries_every_epoch_before_and_after_a_resume(tb_runs):
    for job, seed in (("0", 5), ("1", 0)):
        ea = _accumulator(tb_runs / job)
        tags = ea.Tags()["images"]
        assert sorted(t for t in tags if t.startswith("gallery/val/")) == [f"gallery/val/q{i:02d}" for i in range(3)]
        assert sorted(t for t in tags if t.startswith("gallery/test/")) == ["gallery/test/q00", "gallery/test/q01"]
        steps = [e.step for e in ea.Images("gallery/val/q02")]
        assert len(steps) == 2 and steps[0] < steps[1]  # epochs 0 and 1 (job 1: before the kill and after the resume)
        assert "maps/test" in tags
        assert not (tb_runs / job / "tensorboard" / "projector_config.pbtxt").exists()  # projector=false
        assert _hparams(ea)[0]["seed"] == seed


# --------------------------------------------------------------------------- a real TensorBoard


def _free_port() -> int | None:
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
            s.bind(("127.0.0.1", 0))
            return int(s.getsockname()[1])
    except OSError:
        return None


def _get(url: str, timeout: float = 10.0) -> bytes:
    with urllib.request.urlopen(url, timeout=timeout) as r:  # noqa: S310 - localhost only
        return r.read()


@pytest.mark.slow
def test_a_real_tensorboard_serves_the_hparams_and_images_of_a_multirun(tb_runs, tmp_path):
    sweep = tb_runs
    port = _free_port()
    if port is None:
        pytest.skip("cannot bind a TCP port on 127.0.0.1 here, so no TensorBoard server can start")
    env = {**os.environ, "TF_CPP_MIN_LOG_LEVEL": "3"}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "tensorboard.main",
            "--logdir",
            str(sweep),
            "--host",
            "127.0.0.1",
            "--port",
            str(port),
            "--load_fast",
            "false",
            "--reload_interval",
            "0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        env=env,
        cwd=tmp_path,
    )
    base = f"http://127.0.0.1:{port}"
    statuses = ["STATUS_UNKNOWN", "STATUS_SUCCESS", "STATUS_FAILURE", "STATUS_RUNNING"]
    request = {
        "experimentName": "",
        "allowedStatuses": statuses,
        "startIndex": 0,
        "sliceSize": 100,
        "colParams": [{"hparam": "seed"}, {"metric": {"tag": "test/ar1_fused"}}],
    }

    def ask(path: str, req: dict) -> dict:
        return json.loads(_get(f"{base}/data/plugin/hparams/{path}?request={urllib.parse.quote(json.dumps(req))}"))

    try:
        experiment, rows, last = None, {}, None
        deadline = time.monotonic() + 180
        while time.monotonic() < deadline:  # the server loads the event files in the background: ask until all are in
            if proc.poll() is not None:
                out = proc.stdout.read().decode(errors="replace")
                if "could not bind" in out.lower() or "address already in use" in out.lower():
                    pytest.skip(f"tensorboard could not bind port {port}: {out[-300:]}")
                raise AssertionError(f"tensorboard exited {proc.returncode}:\n{out[-3000:]}")
            try:
                experiment = ask("experiment", {"experimentName": ""})
                groups = ask("session_groups", request)["sessionGroups"]
                rows = {s["name"]: (g["hparams"].get("seed"), s) for g in groups for s in g["sessions"]}
                if len(rows) == 2 and all(
                    {m["name"]["tag"] for m in s["metricValues"]} >= {"test/ar1_fused"} for _, s in rows.values()
                ):
                    break
            except (OSError, ValueError, KeyError) as e:
                last = e
            time.sleep(1.0)
        assert experiment and experiment.get("hparamInfos"), f"no hparams from {base} within 180 s ({last})"
        assert {h["name"] for h in experiment["hparamInfos"]} == HPARAM_KEYS
        assert {m["name"]["tag"] for m in experiment["metricInfos"]} == set(hparam_metric_tags())
        assert set(rows) == {"0/tensorboard", "1/tensorboard"}  # one row per job, the resumed one too
        for name, (seed, session) in rows.items():
            job = sweep / name.split("/")[0]
            assert seed == OmegaConf.load(job / ".hydra" / "config.yaml").seed
            res = json.loads((job / "results.json").read_text())
            metric = {m["name"]["tag"]: m["value"] for m in session["metricValues"]}
            assert metric["test/ar1_fused"] == pytest.approx(res["fused"]["ar1"], abs=1e-3)
        tags = json.loads(_get(f"{base}/data/plugin/images/tags"))
        for run in rows:
            assert {"gallery/val/q00", "gallery/test/q01", "maps/test"} <= set(tags[run])
        query = urllib.parse.urlencode({"run": "1/tensorboard", "tag": "gallery/val/q00"})
        entries = json.loads(_get(f"{base}/data/plugin/images/images?{query}"))
        assert len(entries) == 2  # epoch 0 before the kill, epoch 1 after the resume
        picture = _get(f"{base}/data/plugin/images/individualImage?{entries[-1]['query']}")
        assert picture[:3] == b"\xff\xd8\xff"  # JPEG
        out = tmp_path / "gallery.jpg"
        out.write_bytes(picture)
        with Image.open(out) as im:
            assert im.size == GalleryGeometry().size(3, 5, camera=True)
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
