"""The commands' shared steps: load a model for inference (trained weights required unless told
otherwise), build its engine, and run ``spdnnc predict`` over its sources with a progress bar.

A command hashes its model's weights once (:func:`export_key`): the key answers ``auto``'s
question (:func:`by_cache`) and is handed to the engine (:func:`engine_for`), which reads or
keeps the export under it."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from ...errors import DataError, Location, ModelError
from ..lock import folder_lock
from ..model.config import Task
from ..model.load import Loaded, load_for_inference
from .engines import AUTO, by_work, cache
from .engines.base import Engine
from .engines.common import cache_key
from .engines.factory import make_engine
from .evalrecords import CheckpointInfo
from .evaluate import Evaluation, eval_dataset, evaluate_model
from .options import EvalOptions
from .predict import PredictOptions, Predictor
from .segment import maps_by_name
from .sources import Source, check_outputs, predict_all

Echo = Callable[[str], None]


def load(
    model: Sequence[str], model_file: str | None, random_weights: bool, depth: bool = False
) -> Loaded:
    """A model for inference; one without trained weights refused unless ``random_weights``,
    and with ``depth`` a segmenter's checkpoint (eval and predict score and draw depth maps)."""
    loaded = load_for_inference(list(model), model_file)
    ckpt = loaded.checkpoint
    if depth and ckpt is not None and ckpt.config.task is Task.SEGMENTATION:
        raise ModelError(
            "this checkpoint is a segmenter (--task segmentation): eval and predict take a "
            "depth model",
            Location(str(model[0])),
            hint="its validation mIoU is in its run's log.csv; a gray+seg depth model runs it "
            "on a photo given no --seg",
        )
    if not loaded.trained and not random_weights:
        raise ModelError(
            f"{' '.join(model)[:200]} has no trained weights (it is not a checkpoint): its "
            "predictions would be noise",
            hint="give a checkpoint of 'spdnnc train' (RUN/best.pt), or --random-weights to "
            "run the untrained model anyway",
        )
    return loaded


def engine_for(
    loaded: Loaded,
    engine: str,
    precision: str,
    device: str,
    threads: int | None,
    streaming: bool = False,
    images: int | None = None,
    key: str | None = None,
) -> Engine:
    """The engine for a loaded model (checked against torch in fp32); ``images``: the job's
    size when known (a few images build the torch engine quicker: :mod:`.engines.torch_engine`).
    ``key``: the model's :func:`export_key`, under which its export is read from and kept in
    the disk cache (:mod:`.engines.cache`); None: not kept."""
    return make_engine(
        loaded.model,
        loaded.channels,
        loaded.size,
        engine,
        precision,
        device,
        threads,
        streaming,
        images,
        key,
    )


def export_key(loaded: Loaded, engine: str) -> str | None:
    """The disk cache's key of the loaded model's export (:func:`.engines.common.cache_key`:
    its source sha256, weights and input shape), for ``engine`` other than torch (which never
    exports); None for torch and for untrained weights (new in every process, they would fill
    the cache with exports never read). It hashes every weight: once per command."""
    if engine == "torch" or not loaded.trained:
        return None
    return cache_key(loaded.model, loaded.channels, loaded.size, loaded.plan.source_sha256)


def by_cache(engine: str, key: str | None) -> bool:
    """Whether ``auto`` may count on a quick start of an engine needing an ONNX export: the
    export under ``key`` (:func:`export_key`) is in the disk cache; a named engine: False."""
    return engine == AUTO and key is not None and cache.has(key)


def run_predict(
    loaded: Loaded,
    engine: Engine,
    sources: Sequence[Source],
    segs: Sequence[str],
    out: Path,
    options: PredictOptions,
    keep_frames: bool = False,
    echo: Echo = print,
    segmenter: Callable[[Any], Any] | None = None,
) -> int:
    """Predict every source (images as one stream, then each video) into ``out``, whose lock
    it holds, after every output was checked; returns files written. A gray+seg model takes
    ``segs`` (one map per image, or one folder of maps by name), else ``segmenter``'s maps."""
    images = [s for s in sources if not s.video]
    videos = [s for s in sources if s.video]
    segs = maps_by_name(segs, images)
    if loaded.channels == 2 and segmenter is None and (len(segs) != len(images) or videos):
        raise DataError(
            f"this model takes gray + segmentation: give one --seg per image ({len(images)} "
            f"image(s), {len(segs)} --seg; videos cannot be used)"
        )
    if loaded.channels == 1 and segs:
        raise DataError("this model takes a gray image only; drop --seg")
    check_outputs(sources, segs, out, options, keep_frames)
    predictor = Predictor(engine, loaded.size, loaded.channels, options, segmenter=segmenter)
    with folder_lock(out, "output folder"):
        return predict_all(predictor, sources, segs, out, keep_frames, echo)


def evaluate_checkpoint(checkpoint: str, data: str, opts: EvalOptions) -> Evaluation:
    """evaluate_model through the chosen engine (``auto``: by the split's size); bf16 also in
    fp32, for the PSNR change. The split's files are checked before the engine is built."""
    loaded = load([checkpoint], opts.model_file, opts.random_weights, depth=True)
    dataset = eval_dataset(data, opts.split, loaded.inputs.value, loaded.size, opts.truth)
    images = len(dataset) * (2 if opts.flip_average else 1)

    def run(engine: Engine) -> Evaluation:
        return evaluate_model(
            loaded.model,
            data,
            dataset=dataset,
            engine=engine,
            inputs=loaded.inputs.value,
            size=loaded.size,
            split=opts.split,
            truth=opts.truth,
            batch_size=opts.batch_size,
            median_scaling=opts.median_scaling,
            flip_average=opts.flip_average,
            name=Path(checkpoint).parent.name or "model",
        )

    key = export_key(loaded, opts.engine)  # the weights hashed once: the cache asked, then read
    chosen = by_work(opts.engine, images, by_cache(opts.engine, key))  # auto: torch, a few
    engine = engine_for(
        loaded, chosen, opts.precision, opts.device, opts.threads, False, images, key
    )
    result = run(engine)
    info = result.info
    assert isinstance(info, CheckpointInfo)  # evaluate_model's
    if opts.precision == "bf16":
        same = engine.name if engine.name != "onnxruntime" else "torch"
        fp32 = run(engine_for(loaded, same, "fp32", opts.device, opts.threads, False, images, key))
        info.psnr_fp32 = fp32.metrics["psnr"]
        info.psnr_change_vs_fp32 = result.metrics["psnr"] - fp32.metrics["psnr"]  # type: ignore[operator]
    info.checkpoint = checkpoint
    return result
