"""Randomly initialised GroundingDINO, OWLv2, SAM-family and CLIP models, written with
save_pretrained, for tests (tiny) and timing (full: the real architectures' sizes).

Their outputs are meaningless (random weights); the tokenizers are made here with a small
vocabulary (the embedding tables keep the real vocabulary size where that matters for
timing). Nothing is downloaded. Used by the test suite and ``ranger bench perception``.
"""

from __future__ import annotations

from enum import StrEnum
from pathlib import Path
from typing import Any

import torch

WORDS = (
    "chair",
    "sofa",
    "toilet",
    "bed",
    "tv",
    "monitor",
    "plant",
    "table",
    "sink",
    "bathtub",
    "desk",
    "coffee",
    "cabinet",
    "nightstand",
    "shelf",
    "counter",
    "fridge",
    "lamp",
    "somewhere",
    "to",
    "sit",
    "a",
    "the",
    "photo",
    "of",
)


class ModelSize(StrEnum):
    TINY = "tiny"  # a few thousand parameters, for tests
    FULL = "full"  # the published architecture's size, for timing


def _byte_chars() -> list[str]:
    """The 256 printable stand-ins of byte-level BPE (GPT-2 / CLIP)."""
    keep = [
        *range(ord("!"), ord("~") + 1),
        *range(ord("¡"), ord("¬") + 1),
        *range(ord("®"), ord("ÿ") + 1),
    ]
    out, extra = list(keep), 0
    for b in range(256):
        if b not in keep:
            out.append(256 + extra)
            extra += 1
    return [chr(c) for c in out]


def clip_tokenizer() -> Any:
    """A character-level CLIP BPE tokenizer (no merges): every text tokenizes."""
    from transformers import CLIPTokenizer

    chars = _byte_chars()
    vocab = {c: i for i, c in enumerate(chars)}
    vocab.update({c + "</w>": len(chars) + i for i, c in enumerate(chars)})
    vocab["<|startoftext|>"] = len(vocab)
    vocab["<|endoftext|>"] = len(vocab)
    return CLIPTokenizer(vocab=vocab, merges=[])


def bert_tokenizer() -> Any:
    """A word-level BERT tokenizer over WORDS (other words become [UNK])."""
    from transformers import BertTokenizer

    special = ["[PAD]", "[UNK]", "[CLS]", "[SEP]", "[MASK]", ".", ","]
    return BertTokenizer(vocab={w: i for i, w in enumerate([*special, *WORDS])})


def _clip_text(tok: Any, size: ModelSize) -> dict[str, Any]:
    v = tok.get_vocab()
    ids = dict(
        bos_token_id=v["<|startoftext|>"],
        eos_token_id=v["<|endoftext|>"],
        pad_token_id=v["<|endoftext|>"],
    )
    if size == ModelSize.FULL:
        return dict(vocab_size=49408, **ids)  # the published text tower
    return dict(
        vocab_size=len(v),
        hidden_size=32,
        intermediate_size=37,
        num_hidden_layers=1,
        num_attention_heads=2,
        max_position_embeddings=77,
        **ids,
    )


def save_clip(folder: Path, size: ModelSize = ModelSize.TINY) -> Path:
    """CLIP; FULL is ViT-B/32 (openai/clip-vit-base-patch32)."""
    from transformers import CLIPConfig, CLIPImageProcessorPil, CLIPModel, CLIPProcessor

    torch.manual_seed(0)
    tok = clip_tokenizer()
    if size == ModelSize.FULL:
        cfg = CLIPConfig(
            text_config=_clip_text(tok, size), vision_config=dict(patch_size=32), projection_dim=512
        )
        ip = CLIPImageProcessorPil()
    else:
        vision = dict(
            hidden_size=32,
            intermediate_size=37,
            num_hidden_layers=1,
            num_attention_heads=2,
            image_size=32,
            patch_size=8,
        )
        cfg = CLIPConfig(text_config=_clip_text(tok, size), vision_config=vision, projection_dim=16)
        ip = CLIPImageProcessorPil(
            size={"shortest_edge": 32}, crop_size={"height": 32, "width": 32}
        )
    CLIPModel(cfg).save_pretrained(folder)
    CLIPProcessor(image_processor=ip, tokenizer=tok).save_pretrained(folder)
    return folder


def save_grounding_dino(folder: Path, size: ModelSize = ModelSize.TINY) -> Path:
    """GroundingDINO; FULL is grounding-dino-tiny's architecture (Swin-T + BERT-base)."""
    from transformers import (
        BertConfig,
        GroundingDinoConfig,
        GroundingDinoForObjectDetection,
        GroundingDinoImageProcessorPil,
        GroundingDinoProcessor,
        SwinConfig,
    )

    torch.manual_seed(0)
    tok = bert_tokenizer()
    if size == ModelSize.FULL:
        swin_kw: dict[str, Any] = dict(
            embed_dim=96,
            depths=[2, 2, 6, 2],
            num_heads=[3, 6, 12, 24],
            window_size=7,
            out_indices=[2, 3, 4],
        )
        swin = SwinConfig(**swin_kw)
        cfg = GroundingDinoConfig(backbone_config=swin, text_config=BertConfig())
        ip = GroundingDinoImageProcessorPil()  # 800 px shortest edge, as published
    else:
        swin_kw = dict(
            embed_dim=8,
            depths=[1, 1, 1, 1],
            num_heads=[1, 1, 1, 1],
            window_size=4,
            out_indices=[2, 3, 4],
        )
        swin = SwinConfig(**swin_kw)
        text = BertConfig(
            vocab_size=len(tok.get_vocab()),
            hidden_size=32,
            num_hidden_layers=1,
            num_attention_heads=2,
            intermediate_size=32,
            max_position_embeddings=128,
        )
        cfg = GroundingDinoConfig(
            backbone_config=swin,
            text_config=text,
            d_model=32,
            encoder_layers=1,
            decoder_layers=2,
            encoder_ffn_dim=32,
            decoder_ffn_dim=32,
            encoder_attention_heads=2,
            decoder_attention_heads=2,
            num_queries=30,
            num_feature_levels=3,
            encoder_n_points=2,
            decoder_n_points=2,
            max_text_len=96,
        )
        ip = GroundingDinoImageProcessorPil(size={"shortest_edge": 96, "longest_edge": 160})
    GroundingDinoForObjectDetection(cfg).save_pretrained(folder)
    GroundingDinoProcessor(image_processor=ip, tokenizer=tok).save_pretrained(folder)
    return folder


def save_owlv2(folder: Path, size: ModelSize = ModelSize.TINY) -> Path:
    """OWLv2; FULL is owlv2-base-patch16 (960 px input)."""
    from transformers import (
        Owlv2Config,
        Owlv2ForObjectDetection,
        Owlv2ImageProcessorPil,
        Owlv2Processor,
    )

    torch.manual_seed(0)
    tok = clip_tokenizer()
    if size == ModelSize.FULL:
        vision = dict(image_size=960, patch_size=16)
        cfg = Owlv2Config(
            text_config=_clip_text(tok, size), vision_config=vision, projection_dim=512
        )
        ip = Owlv2ImageProcessorPil()
    else:
        vision = dict(
            hidden_size=32,
            intermediate_size=37,
            num_hidden_layers=1,
            num_attention_heads=2,
            image_size=64,
            patch_size=16,
        )
        # the class head needs the projection as wide as the text tower
        cfg = Owlv2Config(
            text_config=_clip_text(tok, size), vision_config=vision, projection_dim=32
        )
        ip = Owlv2ImageProcessorPil(size={"height": 64, "width": 64})
    Owlv2ForObjectDetection(cfg).save_pretrained(folder)
    Owlv2Processor(image_processor=ip, tokenizer=tok).save_pretrained(folder)
    return folder


def save_sam(folder: Path, size: ModelSize = ModelSize.TINY, vit_b: bool = False) -> Path:
    """SAM; FULL is SlimSAM-uniform-77 (ViT-B pruned to width 168), or SAM ViT-B with vit_b."""
    from transformers import SamConfig, SamImageProcessorPil, SamModel, SamProcessor

    torch.manual_seed(0)
    if size == ModelSize.FULL:
        vision = {} if vit_b else dict(hidden_size=168, mlp_dim=696)
        cfg = SamConfig(vision_config=vision)
        ip = SamImageProcessorPil()  # 1024 px longest edge
    else:
        cfg = SamConfig(
            vision_config=dict(
                hidden_size=16,
                num_hidden_layers=1,
                num_attention_heads=2,
                mlp_dim=32,
                output_channels=16,
                image_size=128,
                patch_size=16,
                window_size=4,
                global_attn_indexes=[0],
                num_pos_feats=8,
            ),
            prompt_encoder_config=dict(
                hidden_size=16, image_size=128, patch_size=16, mask_input_channels=4
            ),
            mask_decoder_config=dict(
                hidden_size=16,
                num_hidden_layers=2,
                num_attention_heads=2,
                mlp_dim=32,
                iou_head_hidden_dim=16,
            ),
        )
        ip = SamImageProcessorPil(
            size={"longest_edge": 128}, pad_size={"height": 128, "width": 128}
        )
    SamModel(cfg).save_pretrained(folder)
    SamProcessor(image_processor=ip).save_pretrained(folder)
    return folder


def save_all(root: Path, size: ModelSize = ModelSize.TINY) -> dict[str, Path]:
    """All four under root; returns name -> folder."""
    return {
        "grounding_dino": save_grounding_dino(root / "grounding_dino", size),
        "owlv2": save_owlv2(root / "owlv2", size),
        "sam": save_sam(root / "sam", size),
        "clip": save_clip(root / "clip", size),
    }
