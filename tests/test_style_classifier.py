"""Loading the style classifier: damaged files are named without torch's weights_only=False advice."""

from __future__ import annotations

import pytest

from mdot_live.core.errors import CheckpointError
from training.evaluation.style_classifier import DEFAULT_PATH, load_style_classifier


@pytest.mark.parametrize("cut", ["half", "garbage", "empty"])
def test_damaged_classifier_is_named_plainly(tmp_path, cut):
    data = DEFAULT_PATH.read_bytes()
    blob = {"half": data[: len(data) // 2], "garbage": bytes(range(256)) * 4, "empty": b""}[cut]
    path = tmp_path / f"{cut}.pt"
    path.write_bytes(blob)
    with pytest.raises(CheckpointError) as info:
        load_style_classifier(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: not a readable style classifier (truncated, damaged")
    assert "weights_only" not in msg and len(msg) < 250
