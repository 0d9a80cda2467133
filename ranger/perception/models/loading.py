"""Loading transformers models from a hub id or a local folder, online or offline.

A model reference is either a folder (it must hold config.json) or a Hugging Face hub id.
Offline, hub ids are looked up in the local hub cache only. Whatever is missing raises one
ModelNotAvailableError naming the model, where it was looked for and the command that
fetches it; nothing is half-initialised because loading happens before any wiring.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import StrEnum
from pathlib import Path
from typing import Any, NamedTuple

import torch

#: the command that pre-downloads the configured models
FETCH_COMMAND = "ranger models fetch --preset paper"


class ModelNotAvailableError(RuntimeError):
    """A configured model could not be found or loaded."""


class DeviceChoice(StrEnum):
    AUTO = "auto"  # cuda when present, else cpu
    CPU = "cpu"
    CUDA = "cuda"


class DTypeChoice(StrEnum):
    FLOAT32 = "float32"
    FLOAT16 = "float16"
    BFLOAT16 = "bfloat16"


@dataclass(frozen=True)
class RuntimeConfig:
    """Where and how models run: device, dtype (float16 only on cuda), images per forward
    pass, offline mode (no network: local folders and the hub cache only) and the hub cache
    folder (None: huggingface_hub's default, HF_HOME)."""

    device: DeviceChoice = DeviceChoice.AUTO
    dtype: DTypeChoice = DTypeChoice.FLOAT32
    batch_size: int = 8
    offline: bool = False
    cache_dir: str | None = None

    def torch_device(self) -> torch.device:
        if self.device == DeviceChoice.AUTO:
            return torch.device("cuda" if torch.cuda.is_available() else "cpu")
        if self.device == DeviceChoice.CUDA and not torch.cuda.is_available():
            raise ModelNotAvailableError("device 'cuda' was asked for but no CUDA GPU is visible")
        return torch.device(self.device.value)

    def torch_dtype(self) -> torch.dtype:
        dt = {
            DTypeChoice.FLOAT32: torch.float32,
            DTypeChoice.FLOAT16: torch.float16,
            DTypeChoice.BFLOAT16: torch.bfloat16,
        }[self.dtype]
        if dt == torch.float16 and self.torch_device().type == "cpu":
            return torch.float32  # half precision convolutions are not implemented on the CPU
        return dt


def is_local(ref: str) -> bool:
    """Whether a model reference names a folder (absolute, ./relative or existing)."""
    return ref.startswith(("/", "./", "../", "~")) or Path(ref).expanduser().is_dir()


def resolve(ref: str, runtime: RuntimeConfig) -> Path | str:
    """The folder or hub id to hand to from_pretrained; raises ModelNotAvailableError when a
    folder lacks config.json or an offline hub id is not in the cache."""
    if is_local(ref):
        path = Path(ref).expanduser()
        if not (path / "config.json").is_file():
            raise ModelNotAvailableError(
                f"model folder {path} has no config.json (looked for {path / 'config.json'}); "
                f"point the configuration at a folder written by save_pretrained, or use a hub id and run `{FETCH_COMMAND}`"
            )
        return path
    if runtime.offline:
        from huggingface_hub import snapshot_download
        from huggingface_hub.errors import LocalEntryNotFoundError

        try:
            return Path(snapshot_download(ref, local_files_only=True, cache_dir=runtime.cache_dir))
        except (LocalEntryNotFoundError, FileNotFoundError, OSError) as e:
            where = runtime.cache_dir or "the Hugging Face cache (HF_HOME)"
            raise ModelNotAvailableError(
                f"model {ref!r} is not in {where} and offline mode is on; "
                f"fetch it first with `{FETCH_COMMAND}` (or set a local folder)"
            ) from e
    return ref


def load_pretrained(cls: Any, ref: str, runtime: RuntimeConfig, **kwargs: Any) -> Any:
    """cls.from_pretrained(ref) with the runtime's offline flag and cache, every failure
    turned into ModelNotAvailableError naming the model and the fetch command."""
    src = resolve(ref, runtime)
    try:
        return cls.from_pretrained(
            src,
            local_files_only=runtime.offline or isinstance(src, Path),
            cache_dir=runtime.cache_dir,
            **kwargs,
        )
    except (OSError, ValueError) as e:
        raise ModelNotAvailableError(
            f"could not load {cls.__name__} from {src!s}: {e}. Fetch the weights with `{FETCH_COMMAND}`"
        ) from e


def load_model(cls: Any, ref: str, runtime: RuntimeConfig) -> Any:
    """A model in eval mode on the runtime's device and dtype."""
    model = load_pretrained(cls, ref, runtime)
    return model.to(device=runtime.torch_device(), dtype=runtime.torch_dtype()).eval()


def fetch(ref: str, cache_dir: str | None = None) -> Path:
    """Download a hub model into the cache (for offline use later); folders are checked."""
    if is_local(ref):
        return Path(resolve(ref, RuntimeConfig(offline=True)))
    from huggingface_hub import snapshot_download

    return Path(snapshot_download(ref, cache_dir=cache_dir))


class LoadedModel(NamedTuple):
    """A processor and its model in eval mode, with the device and dtype inputs go to."""

    processor: Any
    model: Any
    device: torch.device
    dtype: torch.dtype


def load_with_processor(
    model_cls: Any, processor_cls: Any, ref: str, runtime: RuntimeConfig
) -> LoadedModel:
    """The processor and model of one hub id or folder (ModelNotAvailableError if missing)."""
    processor = load_pretrained(processor_cls, ref, runtime)
    model = load_model(model_cls, ref, runtime)
    return LoadedModel(processor, model, runtime.torch_device(), runtime.torch_dtype())
