"""Items 5, 8 and 10 of issue 15: training runs never mix, checkpoints are checked before use."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

torch = pytest.importorskip("torch")
pytest.importorskip("safetensors")

from safetensors import safe_open  # noqa: E402
from safetensors.torch import save_file  # noqa: E402

from model._helpers import tiny_train_config  # noqa: E402
from spr_reference.model import checkpoint as checkpoint_module  # noqa: E402
from spr_reference.model.checkpoint import load_checkpoint  # noqa: E402
from spr_reference.model.data import synthetic_samples  # noqa: E402
from spr_reference.model.errors import CheckpointError, ModelError  # noqa: E402
from spr_reference.model.train import latest_checkpoint, train  # noqa: E402

SHIPPED = sorted((Path(checkpoint_module.__file__).parent / "checkpoints").glob("*.safetensors"))
QUIET = {"log": lambda _: None}


@pytest.fixture(scope="module")
def samples() -> list[object]:
    torch.set_num_threads(1)
    return synthetic_samples(24, image_size=32, chunk=2, rng=np.random.default_rng(0))


@pytest.fixture(scope="module")
def run(tmp_path_factory: pytest.TempPathFactory, samples: list[object]) -> Path:
    out = tmp_path_factory.mktemp("run")
    train(samples, tiny_train_config(steps=4), out, **QUIET)  # type: ignore[arg-type]
    return out


def test_item5_no_resume_refuses_a_used_folder(tmp_path: Path, run: Path, samples: list[object]) -> None:
    out = tmp_path / "used"
    shutil.copytree(run, out)
    before = {p.name: p.stat().st_mtime_ns for p in out.rglob("*")}
    message = (
        f"{out} already holds a training run (model.safetensors, metrics.jsonl, checkpoints/); "
        "train into a new folder"
    )
    with pytest.raises(ModelError, match=re.escape(message)):
        train(samples, tiny_train_config(steps=2), out, resume=False, **QUIET)  # type: ignore[arg-type]
    assert {p.name: p.stat().st_mtime_ns for p in out.rglob("*")} == before


def test_item5_and_8_a_resumed_run_keeps_one_consistent_metrics_log(
    tmp_path: Path, run: Path, samples: list[object]
) -> None:
    out = tmp_path / "killed"
    (out / "checkpoints").mkdir(parents=True)
    for name in ("step-000002.safetensors", "step-000002.optim.safetensors"):
        shutil.copy(run / "checkpoints" / name, out / "checkpoints" / name)
    metrics = (run / "metrics.jsonl").read_text().splitlines()
    # killed after writing step 4's metrics but before its checkpoint, with a temp file left behind
    (out / "metrics.jsonl").write_text("\n".join(metrics) + '\n{"step": 6, "torn')
    (out / "checkpoints" / ".step-000004.safetensors.999999999.tmp").write_bytes(b"torn")
    assert latest_checkpoint(out) is not None
    train(samples, tiny_train_config(steps=4), out, **QUIET)  # type: ignore[arg-type]
    steps = [json.loads(line)["step"] for line in (out / "metrics.jsonl").read_text().splitlines()]
    assert steps == [2, 4]
    assert not list(out.rglob(".*.tmp*"))


@pytest.fixture(scope="module")
def shipped() -> tuple[dict[str, object], dict[str, str]]:
    with safe_open(str(SHIPPED[0]), framework="pt") as f:
        return {k: f.get_tensor(k) for k in f.keys()}, dict(f.metadata())  # noqa: SIM118


def test_item10_the_shipped_checkpoints_load_with_and_without_a_hash() -> None:
    """Files exported before the weights' hash was stored still load; newer ones carry it, checked."""
    assert len(SHIPPED) == 7
    hashed = set()
    for path in SHIPPED:
        with safe_open(str(path), framework="pt") as f:
            if "sha256" in (f.metadata() or {}):
                hashed.add(path.name)
        assert load_checkpoint(path).net.num_parameters() > 0
    # the LIBERO-Object model and its baseline (exported 2026-12-15), the stack model and its baseline
    assert hashed == {
        "libero_object.safetensors",
        "libero_object-baseline.safetensors",
        "stack.safetensors",
        "stack-baseline.safetensors",
    }


@pytest.mark.parametrize("value", [float("nan"), float("inf")])
def test_item10_non_finite_weights_are_refused(
    tmp_path: Path, shipped: tuple[dict, dict], value: float
) -> None:
    tensors, metadata = shipped
    bad = dict(tensors)
    bad["answer_pos"] = bad["answer_pos"].clone()
    bad["answer_pos"][3, 5] = value
    path = tmp_path / "bad.safetensors"
    unhashed = {k: v for k, v in metadata.items() if k != "sha256"}  # a file from before the hash
    save_file(bad, str(path), metadata=unhashed)
    with pytest.raises(CheckpointError, match=re.escape("tensor 'answer_pos' holds NaN or infinite values")):
        load_checkpoint(path)


def test_item10_corrupted_weights_fail_their_hash(tmp_path: Path) -> None:
    ckpt = load_checkpoint(SHIPPED[0])
    path = checkpoint_module.save_checkpoint(
        tmp_path / "m.safetensors", ckpt.net, ckpt.tokenizer, ckpt.stats, half=True
    )
    assert load_checkpoint(path).info == {}
    data = bytearray(path.read_bytes())
    data[-200] ^= 0x01  # one bit of one weight (still finite)
    path.write_bytes(bytes(data))
    with pytest.raises(CheckpointError, match=re.escape("the weights do not match their sha256")):
        load_checkpoint(path)


@pytest.mark.parametrize(("field", "value"), [("d_model", 1024), ("layers", 12), ("max_answer_tokens", 1024)])
def test_item10_crafted_metadata_is_refused_before_the_network_is_built(
    tmp_path: Path, shipped: tuple[dict, dict], monkeypatch: pytest.MonkeyPatch, field: str, value: int
) -> None:
    tensors, metadata = shipped
    config = json.loads(metadata["config"])
    config[field] = value
    path = tmp_path / "crafted.safetensors"
    save_file(tensors, str(path), metadata={**metadata, "config": json.dumps(config)})
    real = checkpoint_module.SPRNet

    def only_on_meta(*args: object, **kwargs: object) -> object:
        assert torch.empty(0).device.type == "meta", "a network was built on a real device"
        return real(*args, **kwargs)

    monkeypatch.setattr(checkpoint_module, "SPRNet", only_on_meta)
    with pytest.raises(CheckpointError, match=re.escape("the weights do not match the stored config")):
        load_checkpoint(path)
