"""The `grounded_sam` segmenter: its numpy post-processing on hand-made logits, then the real
loading and inference code over tiny randomly initialised Grounding DINO and SAM models (built
and saved here; no download) on citysim frames, the one-line errors, and PRPSearcher episodes
with it on citysim and on the loopback AirSim double."""
from __future__ import annotations

import copy
import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from avos_core import plugins
from avos_core.config import InvalidConfig, build
from avos_core.errors import AvosError
from avos_core.types import Pose, Task
from avos_plugins.grounded_sam.boxes import iou, label_boxes, nms, text_passes, token_owners

from conftest import read_jsonl, run_avos

PROMPTS = ["car", "police car", "building", "tree"]


# --- post-processing (numpy only) -----------------------------------------------------------

def test_text_passes_join_prompts_and_split_at_the_token_budget():
    words = lambda text: len(text.split()) + 2  # noqa: E731  (a whitespace "tokenizer" with CLS and SEP)
    one = text_passes(["Police Car", "tree.top"], words, 100)
    assert [p.text for p in one] == ["police car. tree top."] and one[0].prompts == (0, 1)
    assert [one[0].text[a:b] for a, b in one[0].spans] == ["police car", "tree top"]
    many = text_passes(["a b", "c d", "e f", "g"], words, 6)  # "a b. c d." is 4 words + 2
    assert [p.prompts for p in many] == [(0, 1), (2, 3)]
    assert all(words(p.text) <= 6 for p in many)


def test_tokens_map_to_prompts_and_a_box_takes_the_whole_phrase():
    offsets = [(0, 0), (0, 6), (7, 10), (10, 11), (12, 15), (15, 16), (0, 0)]  # [CLS] police car . car . [SEP]
    owners = token_owners(offsets, [(0, 10), (12, 15)])
    assert owners.tolist() == [-1, 0, 0, -1, 1, -1, -1]
    probs = np.array([[0.9, 0.2, 0.95, 0.9, 0.9, 0.9, 0.9],   # only "car" fires: "car", not "police car"
                      [0.0, 0.9, 0.8, 0.0, 0.7, 0.0, 0.0],    # both words of "police car" fire
                      [0.9, 0.1, 0.1, 0.9, 0.1, 0.9, 0.9],    # only the special tokens fire: nothing
                      [0.0, 0.3, 0.3, 0.0, 0.2, 0.0, 0.0]])   # under the box threshold
    keep, label, score = label_boxes(probs, owners, 2, box_threshold=0.4, text_threshold=0.25)
    assert keep.tolist() == [0, 1] and label.tolist() == [1, 0]
    assert score.tolist() == [0.95, 0.9]
    # a text threshold above the phrase's mean drops the box whose second word did not fire
    keep, label, _ = label_boxes(probs, owners, 2, box_threshold=0.4, text_threshold=0.8)
    assert keep.tolist() == [0, 1] and label.tolist() == [1, 0]
    keep, _, _ = label_boxes(probs, owners, 2, box_threshold=0.4, text_threshold=0.86)
    assert keep.tolist() == [0]
    assert len(label_boxes(probs, owners, 2, box_threshold=1.0, text_threshold=0.0)[0]) == 0


def test_nms_per_label_and_across_labels():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [0, 0, 10, 10], [50, 50, 60, 60]], float)
    scores = np.array([0.9, 0.8, 0.7, 0.6])
    labels = np.array([0, 0, 1, 0])
    assert iou(boxes[0], boxes[1:2])[0] == pytest.approx(81 / 119)
    assert nms(boxes, scores, labels, 0.5, per_label=True).tolist() == [0, 2, 3]
    assert nms(boxes, scores, labels, 0.5, per_label=False).tolist() == [0, 3]
    assert nms(boxes, scores, labels, 1.0, per_label=False).tolist() == [0, 1, 2, 3]
    assert nms(boxes, scores, labels, 0.7, per_label=True).tolist() == [0, 1, 2, 3]


@pytest.mark.parametrize("field, value", [("box_threshold", 1.5), ("text_threshold", -0.1), ("nms_iou", 0.0),
                                          ("max_boxes", 0), ("sam_batch_size", 0), ("detector", " "),
                                          ("classes", ["car", ""]), ("device", "tpu"), ("dtype", "int8"),
                                          ("nms_scope", "image")])
def test_bad_values_fail_before_any_model_loads(field, value):
    plugins.load_plugins()
    with pytest.raises(InvalidConfig) as e:
        build("segmenter", {"name": "grounded_sam", "detector": "/nonexistent", field: value}, "segmenter")
    msg = str(e.value)
    assert f"segmenter.{field}" in msg and "valid:" in msg and "\n" not in msg, msg


# --- the real models, tiny and random ----------------------------------------------------------

from tiny_grounded_sam import build as build_tiny  # noqa: E402  (imports torch only when called)


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> tuple[Path, Path]:
    # `make test` installs the extra (dev includes it); a venv without it skips these, saying why
    pytest.importorskip("torch", reason="the [vision] extra (pip install -e .[vision])")
    pytest.importorskip("transformers", reason="the [vision] extra (pip install -e .[vision])")
    return build_tiny(tmp_path_factory.mktemp("tiny"))


@pytest.fixture(scope="module")
def frame():
    from avos_plugins.citysim.scenes import scene_info

    plugins.load_plugins()
    sim = build("simulator", {"name": "citysim", "width": 160, "height": 120}, "simulator")
    s = scene_info("1")
    start = Pose((s.x_min + s.x_max) / 2, (s.y_min + s.y_max) / 2, 20.0, 0.0, -20.0)
    obs = sim.reset(Task("t1", s, "easy", "", "a thing", (0.0, 0.0, 0.0), start, extras={"scene_seed": 0}))
    sim.close()
    return obs


def seg(tiny, **over):
    d, s = tiny
    return build("segmenter", {"name": "grounded_sam", "detector": str(d), "sam": str(s), "box_threshold": 0.0,
                               "text_threshold": 0.0, **over}, "segmenter")


@pytest.fixture(scope="module")
def loose(tiny):
    return seg(tiny)


def variant(base, **over):
    """`base` with other inference options and the same loaded models (loading is tested on its own)."""
    from avos_core.interfaces import check_choices

    out = copy.copy(base)
    out.cfg = dataclasses.replace(base.cfg, **over)
    check_choices(out.cfg, "segmenter")
    out.models = copy.copy(base.models)
    out.models.cfg = out.cfg
    return out


def test_outputs_have_the_interface_shapes_and_dtypes(loose, frame):
    det = loose.segment(frame, PROMPTS)
    h, w = frame.rgb.shape[:2]
    n = len(det)
    assert 0 < n <= 20  # max_boxes
    assert det.masks.shape == (n, h, w) and det.masks.dtype == bool and det.masks.reshape(n, -1).any(axis=1).all()
    assert det.boxes.shape == (n, 4) and det.boxes.dtype == np.float64
    assert (det.boxes[:, 0] <= det.boxes[:, 2]).all() and (det.boxes[:, 1] <= det.boxes[:, 3]).all()
    assert det.boxes.min() >= 0 and (det.boxes[:, [0, 2]] <= w).all() and (det.boxes[:, [1, 3]] <= h).all()
    assert det.scores.shape == (n,) and det.scores.dtype == np.float64 and ((det.scores > 0) & (det.scores <= 1)).all()
    assert list(det.scores) == sorted(det.scores, reverse=True)
    assert set(det.labels) <= set(PROMPTS)
    again = loose.segment(frame, PROMPTS)  # inference is deterministic
    assert again.labels == det.labels and np.array_equal(again.masks, det.masks) and np.allclose(again.boxes, det.boxes)
    assert not loose.privileged and loose.vocabulary() == loose.cfg.classes


def test_thresholds_cap_and_empty_prompts(loose, frame):
    assert len(variant(loose, box_threshold=1.0).segment(frame, PROMPTS)) == 0
    none = variant(loose, text_threshold=1.0).segment(frame, PROMPTS)
    assert len(none) == 0 and none.masks.shape == (0, *frame.rgb.shape[:2])
    full = loose.segment(frame, PROMPTS)
    top = variant(loose, max_boxes=3).segment(frame, PROMPTS)
    assert top.labels == full.labels[:3] and np.allclose(top.scores, full.scores[:3])
    mid = variant(loose, box_threshold=float(np.median(full.scores))).segment(frame, PROMPTS)
    assert 0 < len(mid) < len(full) and (mid.scores > np.median(full.scores)).all()
    assert len(loose.segment(frame, [])) == 0 and len(loose.segment(frame, ["  "])) == 0


def test_labels_come_only_from_the_prompts_as_given(loose, frame):
    det = loose.segment(frame, ["Police Car", "police car", "TREE"])  # the same phrase twice: one prompt
    assert det.labels and set(det.labels) <= {"Police Car", "TREE"}
    assert set(loose.segment(frame, ["tree"]).labels) == {"tree"}


def test_nms_bounds_the_overlap_of_kept_boxes(loose, frame):
    def worst(det, same_label):
        out = 0.0
        for i in range(len(det)):
            for j in range(i):
                if not same_label or det.labels[i] == det.labels[j]:
                    out = max(out, float(iou(det.boxes[i], det.boxes[j:j + 1])[0]))
        return out

    off = variant(loose, nms_iou=1.0, max_boxes=30).segment(frame, PROMPTS)
    thr = worst(off, True) / 2  # half the largest overlap of two boxes of one label: NMS must remove one
    assert thr > 0
    per = variant(loose, nms_iou=thr, max_boxes=30).segment(frame, PROMPTS)
    across = variant(loose, nms_iou=thr, nms_scope="all", max_boxes=30).segment(frame, PROMPTS)
    assert worst(per, True) <= thr and worst(across, False) <= thr
    assert len(off) > len(per) >= len(across)


def test_sam_batching_does_not_change_the_masks(loose, frame):
    a = loose.segment(frame, PROMPTS)
    b = variant(loose, sam_batch_size=1).segment(frame, PROMPTS)
    assert a.labels == b.labels and np.array_equal(a.masks, b.masks)
    # each mask follows its own box through the batches: reversed boxes, reversed masks
    boxes = a.boxes[:6]
    m = variant(loose, sam_batch_size=4).models.masks(frame.rgb, boxes)
    assert np.array_equal(loose.models.masks(frame.rgb, boxes[::-1].copy()), m[::-1])
    assert len({mk.tobytes() for mk in m}) > 1  # the masks depend on the box


def test_prompts_longer_than_the_text_budget_run_in_several_passes(tmp_path, frame):
    from avos_plugins.grounded_sam.models import GroundedSam

    tiny16 = build_tiny(tmp_path, max_text_len=16)
    s = seg(tiny16, max_boxes=30, nms_iou=1.0)
    vocab = s.vocabulary()
    passes = text_passes(vocab, s.models._tokens, s.models.max_tokens)
    assert len(passes) > 3 and sorted(i for p in passes for i in p.prompts) == list(range(len(vocab)))
    det = s.segment(frame, vocab)
    assert set(det.labels) <= set(vocab)
    first = set(vocab[i] for i in passes[0].prompts)
    assert set(det.labels) - first, "labels from the later passes too"
    assert isinstance(s.models, GroundedSam)


def test_device_and_dtype_selection(tiny, loose, frame):
    import torch

    from avos_plugins.grounded_sam.models import resolve_device, resolve_dtype

    assert resolve_device("auto", True) == "cuda" and resolve_device("auto", False) == "cpu"
    assert resolve_device("cpu", True) == "cpu"
    assert resolve_dtype("auto", "cuda") == torch.float16 and resolve_dtype("auto", "cpu") == torch.float32
    with pytest.raises(AvosError, match="segmenter.device=cuda but torch .* sees no CUDA device"):
        resolve_device("cuda", False)
    with pytest.raises(AvosError, match="segmenter.dtype=float16 needs device cuda"):
        resolve_dtype("float16", "cpu")
    s = seg(tiny, dtype="bfloat16", device="cpu")
    assert s.models.device == "cpu" and next(s.models.sam.parameters()).dtype == torch.bfloat16
    det = s.segment(frame, PROMPTS)
    assert det.masks.dtype == bool and det.boxes.dtype == np.float64 and det.scores.dtype == np.float64
    if not torch.cuda.is_available():
        assert loose.models.device == "cpu" and next(loose.models.detector.parameters()).dtype == torch.float32
        with pytest.raises(AvosError, match="sees no CUDA device"):
            seg(tiny, device="cuda")


def test_missing_or_wrong_models_fail_on_one_line(tiny, tmp_path):
    d, s = tiny
    cases = [
        ({"detector": str(tmp_path / "nope")}, "segmenter.detector='" + str(tmp_path / "nope") + "' is not a directory"),
        ({"sam": "facebook/sam-vit-huge", "cache_dir": str(tmp_path / "cache")},
         "segmenter.sam='facebook/sam-vit-huge' is not in the Hugging Face cache (" + str(tmp_path / "cache")
         + ") and downloads are off (segmenter.allow_download=false); fetch it once with "
           "`hf download facebook/sam-vit-huge`"),
        ({"sam": str(d)}, f"segmenter.sam='{d}' is a 'grounding-dino' model, not 'sam'"),
    ]
    partial = tmp_path / "partial"
    partial.mkdir()
    shutil.copy(s / "config.json", partial / "config.json")
    cases.append(({"sam": str(partial)}, f"segmenter.sam='{partial}' cannot be loaded"))
    for over, expected in cases:
        with pytest.raises(AvosError) as e:
            seg(tiny, **over)
        msg = str(e.value)
        assert msg.startswith("segmenter 'grounded_sam': ") and expected in msg and "\n" not in msg, msg


def _error(fn) -> AvosError:
    with pytest.raises(AvosError) as e:
        fn()
    return e.value


def test_incomplete_weights_are_refused_not_filled_with_random_ones(tiny, tmp_path):
    from safetensors.numpy import load_file, save_file

    d, s = tiny
    cut = tmp_path / "cut"
    shutil.copytree(s, cut)
    weights = load_file(cut / "model.safetensors")
    dropped = sorted(k for k in weights if k.startswith("mask_decoder."))[0]
    del weights[dropped]
    save_file(weights, cut / "model.safetensors", metadata={"format": "pt"})
    msg = str(_error(lambda: seg(tiny, sam=str(cut))))
    assert f"segmenter.sam='{cut}' lacks 1 weight(s) of a sam model (e.g. {dropped})" in msg


# --- through the CLI ------------------------------------------------------------------------------

def citysim_args(tiny, out, *extra):
    d, s = tiny
    return ["dataset=citysim_mini", "dataset.limit=1", "runner.step_limit=3", "runner.progress=false",
            "segmenter=grounded_sam", f"segmenter.detector={d}", f"segmenter.sam={s}", f"hydra.run.dir={out}", *extra]


def test_without_the_extra_the_run_stops_at_start_on_one_line(tiny, tmp_path):
    fake = tmp_path / "no_torch"
    (fake / "torch").mkdir(parents=True)
    (fake / "torch" / "__init__.py").write_text("raise ModuleNotFoundError(\"No module named 'torch'\", name='torch')\n")
    p = run_avos(*citysim_args(tiny, tmp_path / "run"), env={"PYTHONPATH": str(fake)})
    err = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith("generating ")]  # a first use generates the benchmark, with its bar
    assert p.returncode != 0 and len(err) == 1, p.stderr
    assert err[0] == ("avos: error: segmenter 'grounded_sam' needs torch and transformers (torch is not installed): "
                      "pip install -e .[vision]"), err[0]
    assert not (tmp_path / "run" / "results.jsonl").exists()


def test_offline_hub_id_stops_at_start_on_one_line(tiny, tmp_path):
    out = tmp_path / "run"
    p = run_avos(*citysim_args(tiny, out, "segmenter.detector=IDEA-Research/grounding-dino-tiny",
                               "segmenter.allow_download=true", f"segmenter.cache_dir={tmp_path / 'cache'}"),
                 env={"HF_HUB_OFFLINE": "1"})
    err = [ln for ln in p.stderr.splitlines() if ln.strip() and not ln.startswith("generating ")]  # a first use generates the benchmark, with its bar
    assert p.returncode != 0 and len(err) == 1, p.stderr
    assert "segmenter.detector='IDEA-Research/grounding-dino-tiny' is not in the Hugging Face cache" in err[0]
    assert "downloads are off (HF_HUB_OFFLINE=1)" in err[0] and "hf download IDEA-Research/grounding-dino-tiny" in err[0]


def test_prpsearcher_episode_on_citysim(tiny, tmp_path):
    out = tmp_path / "run"
    run_avos(*citysim_args(tiny, out, "segmenter.box_threshold=0.0", "segmenter.text_threshold=0.0"), check=True)
    (rec,) = read_jsonl(out / "results.jsonl")
    assert rec["error"] is None and rec["agent"] == "prpsearcher" and rec["privileged_perception"] is False
    assert 1 <= rec["steps"] <= 3 and len(rec["trace"]) == rec["steps"]
    cfg = json.loads((out / "run.json").read_text())["config"]["segmenter"]
    assert cfg["name"] == "grounded_sam" and cfg["box_threshold"] == 0.0


def test_prpsearcher_episode_on_the_airsim_double(tiny, tmp_path):
    from airsim_server import FakeAirSim, task_world, write_published_tasks

    tasks = write_published_tasks(tmp_path / "tasks")
    d, s = tiny
    out = tmp_path / "run"
    with FakeAirSim(world=task_world) as srv:
        run_avos("simulator=airsim", "dataset=boxes_tasks", "agent=prpsearcher", "segmenter=grounded_sam",
                 f"segmenter.detector={d}", f"segmenter.sam={s}", "segmenter.box_threshold=0.0",
                 "segmenter.text_threshold=0.0", "runner.progress=false", "dataset.limit=1", "runner.step_limit=3",
                 f"simulator.port={srv.port}", "simulator.settle_s=0",
                 f"simulator.target_objects_file={tasks.parent / 'objects.json'}", f"hydra.run.dir={out}",
                 tasks=tasks, check=True)
        images = sum(m == "simGetImages" for m, _ in srv.calls)
    (rec,) = read_jsonl(out / "results.jsonl")
    assert rec["error"] is None and rec["agent"] == "prpsearcher" and rec["privileged_perception"] is False
    assert 1 <= rec["steps"] <= 3 and images >= rec["steps"]
